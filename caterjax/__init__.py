"""caterjax: a differentiable simulator of a caterpillar-inspired SMA soft robot."""

from .crawl import CrawlModel
from .errors import InputError
from .gait import Gait, wave_gait
from .integrator import simulate, simulate_batch
from .lift import LiftModel
from .params import PRESETS, CrawlParams, LiftParams, lift_params, preset
from .state import State
from .trajectory import (
    Trajectory,
    displacement,
    mean_speed,
    peak_angle,
    time_to_angle,
)

__all__ = [
    "CrawlModel",
    "CrawlParams",
    "Gait",
    "InputError",
    "LiftModel",
    "LiftParams",
    "PRESETS",
    "State",
    "Trajectory",
    "displacement",
    "lift_params",
    "mean_speed",
    "peak_angle",
    "preset",
    "simulate",
    "simulate_batch",
    "time_to_angle",
    "wave_gait",
]
