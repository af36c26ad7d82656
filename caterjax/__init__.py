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

from __future__ import annotations

import importlib

from .version import version

__version__ = version()

# each public name and the module it is defined in, relative to the package ("" for a
# subpackage of its own name). Imported when first used (PEP 562), not by `import
# caterjax`: the command line's entry point imports the package before it can stop
# at a Ctrl-C in one line, and jax's import is most of the 1-3 s a command starts in
_WHERE = {
    "models": "",
    "optimize": "design.optimize",
    "load_optimize_spec": "design.optimize_spec",
    "load_spec": "design.spec",
    "parse_spec": "design.spec",
    "run_sweep": "design.sweep",
    "InputError": "errors",
    "FitResult": "inference.identify",
    "identify": "inference.identify",
    "EventTime": "inference.measurements",
    "Experiment": "inference.measurements",
    "PointValue": "inference.measurements",
    "TraceMeasurement": "inference.measurements",
    "Problem": "inference.problem",
    "load_recipe": "io.recipe",
    "MeasuredTrace": "io.traces",
    "load_trace": "io.traces",
    "CrawlModel": "models",
    "CrawlParams": "models",
    "Gait": "models",
    "LiftModel": "models",
    "LiftParams": "models",
    "MetricInfo": "models",
    "Model": "models",
    "Panel": "models",
    "PlanarModel": "models",
    "PlanarParams": "models",
    "Programme": "models",
    "State": "models",
    "Trajectory": "models",
    "lift_params": "models",
    "register": "models",
    "wave_gait": "models",
    "preset": "models.registry",
    "displacement": "models.trajectory",
    "mean_speed": "models.trajectory",
    "peak_angle": "models.trajectory",
    "time_to_angle": "models.trajectory",
    "FreeParameter": "optim.bounds",
    "Settings": "optim.engine",
    "ARS222": "solvers",
    "ExactFlow": "solvers",
    "IMEXEuler": "solvers",
    "simulate": "solvers",
    "simulate_batch": "solvers",
    "simulate_batch_to_tol": "solvers",
}


def __getattr__(name: str):
    if name not in _WHERE:
        raise AttributeError(f"module 'caterjax' has no attribute {name!r}")
    where = _WHERE[name]
    value = (
        importlib.import_module(f".{name}", __name__)
        if where == ""
        else getattr(importlib.import_module(f".{where}", __name__), name)
    )
    globals()[name] = value  # looked up once
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})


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
