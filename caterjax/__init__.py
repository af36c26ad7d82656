"""caterjax: a differentiable simulator of a caterpillar-inspired SMA soft robot."""

from .design.optimize import load_optimize_spec, optimize
from .design.spec import load_spec
from .design.sweep import run_sweep
from .errors import InputError
from .inference.identify import FitResult, identify
from .inference.measurements import EventTime, Experiment, PointValue, TraceMeasurement
from .inference.problem import FreeParameter, Problem
from .io.recipe import load_recipe
from .io.traces import MeasuredTrace, load_trace
from .models.crawl import CrawlModel
from .models.gait import Gait, wave_gait
from .models.lift import LiftModel
from .models.parameters import PRESETS, CrawlParams, LiftParams, lift_params, preset
from .models.state import State
from .optim.engine import Settings
from .solvers.integrate import simulate, simulate_batch
from .solvers.trajectory import (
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
