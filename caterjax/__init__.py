"""caterjax: a differentiable simulator of a caterpillar-inspired SMA soft robot."""

from .crawl import CrawlModel
from .design_opt import load_optimize_spec, optimize
from .designs import load_spec
from .errors import InputError
from .fitting import FreeParameter, Problem
from .gait import Gait, wave_gait
from .identification import FitResult, identify
from .integrator import simulate, simulate_batch
from .lift import LiftModel
from .measurements import EventTime, Experiment, PointValue, TraceMeasurement
from .optimizer import Settings
from .params import PRESETS, CrawlParams, LiftParams, lift_params, preset
from .recipe import load_recipe
from .state import State
from .sweep import run_sweep
from .traces import MeasuredTrace, load_trace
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
    "EventTime",
    "Experiment",
    "FitResult",
    "FreeParameter",
    "Gait",
    "InputError",
    "LiftModel",
    "LiftParams",
    "MeasuredTrace",
    "PRESETS",
    "PointValue",
    "Problem",
    "Settings",
    "State",
    "TraceMeasurement",
    "Trajectory",
    "displacement",
    "identify",
    "lift_params",
    "load_optimize_spec",
    "load_recipe",
    "load_spec",
    "load_trace",
    "mean_speed",
    "optimize",
    "peak_angle",
    "preset",
    "run_sweep",
    "simulate",
    "simulate_batch",
    "time_to_angle",
    "wave_gait",
]
