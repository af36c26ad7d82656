"""caterjax: a differentiable simulator of a caterpillar-inspired SMA soft robot.

The public API, re-exported from the layers (models -> solvers -> optim -> inference,
design -> io, report -> cli; docs/architecture.md). SI units throughout (angles in
rad, temperatures in degC); README "Python" has worked examples.

Simulate:   CrawlModel / LiftModel / PlanarModel (static configuration) with
            CrawlParams / LiftParams / PlanarParams (pytrees; .replace, .info(name)
            for unit and range; preset(model, name)); simulate(model, params, t_end)
            -> Trajectory (t (N+1,) in s, q and v (N+1, n_q), T (N+1, n_T) in degC,
            ok: the run can be trusted; help(Trajectory)); simulate_batch for many
            designs at once (a 1-D array per varied parameter), simulate_batch_to_tol.
            jit, vmap and grad work over params (t_end and dt are static).
Metrics:    displacement, mean_speed (per segment, m, m/s), time_to_angle,
            peak_angle (a lift's phi, s and rad).
Fit:        load_trace (a trace CSV, data/README.md), load_recipe (a TOML recipe,
            fit/README.md) or Problem(experiments, measurements, free) from
            Experiment, EventTime / PointValue / TraceMeasurement, FreeParameter;
            identify(problem, Settings(...)) -> FitResult.
Design:     load_spec / parse_spec and run_sweep (sweeps/README.md);
            load_optimize_spec and optimize.
Bad input raises InputError (a ValueError) naming the argument, the value and what
is allowed.
"""

from . import models  # the subpackage; its registry look-ups: models.get, models.names
from .design.optimize import optimize
from .design.optimize_spec import load_optimize_spec
from .design.spec import load_spec, parse_spec
from .design.sweep import run_sweep
from .errors import InputError
from .inference.identify import FitResult, identify
from .inference.measurements import EventTime, Experiment, PointValue, TraceMeasurement
from .inference.problem import Problem
from .io.recipe import load_recipe
from .io.traces import MeasuredTrace, load_trace
from .models import (
    CrawlModel,
    CrawlParams,
    Gait,
    LiftModel,
    LiftParams,
    MetricInfo,
    Model,
    Panel,
    PlanarModel,
    PlanarParams,
    Programme,
    State,
    Trajectory,
    lift_params,
    register,
    wave_gait,
)
from .models.registry import preset
from .models.trajectory import displacement, mean_speed, peak_angle, time_to_angle
from .optim.bounds import FreeParameter
from .optim.engine import Settings
from .solvers import (
    ARS222,
    ExactFlow,
    IMEXEuler,
    simulate,
    simulate_batch,
    simulate_batch_to_tol,
)
from .version import version

__version__ = version()

__all__ = [
    "ARS222",
    "ExactFlow",
    "CrawlModel",
    "CrawlParams",
    "EventTime",
    "Experiment",
    "FitResult",
    "FreeParameter",
    "Gait",
    "IMEXEuler",
    "InputError",
    "LiftModel",
    "LiftParams",
    "MeasuredTrace",
    "MetricInfo",
    "Model",
    "Panel",
    "PlanarModel",
    "PlanarParams",
    "Programme",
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
    "models",
    "optimize",
    "parse_spec",
    "peak_angle",
    "preset",
    "register",
    "run_sweep",
    "simulate",
    "simulate_batch",
    "simulate_batch_to_tol",
    "time_to_angle",
    "wave_gait",
]
