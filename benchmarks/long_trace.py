"""What a fit to a long trace spends its time on: load, fit, profiles, figures, JSON.

    python benchmarks/long_trace.py make DIR ROWS [ROWS ...]
    python benchmarks/long_trace.py time DIR/rows_ROWS.toml [REPEATS]

`make` writes DIR/rows_ROWS.csv, a SYNTHETIC instant crawl trace of ROWS samples of
x1 and x2 (m) evenly over 0-6 s (off the step grid) with their sigma columns, and
DIR/rows_ROWS.toml, the recipe of fit/synthetic_crawl_instant.toml on it (`profile`
on; DIR/rows_ROWS_noprof.toml has it off). The trace is that recipe's truth
(k_E_hot = 8, k_C_hot = 12 N/m, delta_E = 0.08 m) simulated at the model's step (1 ms,
float64) and read at the sample times by linear interpolation, as a fit reads its
model, plus Gaussian noise of 1e-3 m (seed 1).

`time` runs the steps of `caterjax fit` one after the other in this process and prints
each one's wall time: load (the recipe and its trace), the fit (`identify`; the
compilation cache is off) and, inside it, the optimiser, the Gauss-Newton analysis,
the profiles, the residual table, the step's error and XLA's compilation on the main
thread; then result.json's dictionary, its writing and the three figures (into
DIR/out_ROWS/). REPEATS (default 1) repeats it all, each time from a fresh load (cold
programs), and prints the median of each step. For the whole command, time
`caterjax fit DIR/rows_ROWS.toml --out D` (its compilation cache off:
`CATERJAX_CACHE_DIR=`).
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("CATERJAX_CACHE_DIR", "")

from caterjax.cli.main import configure_jax  # noqa: E402

configure_jax()

import numpy as np  # noqa: E402

TRUTH = {"k_E_hot": 8.0, "k_C_hot": 12.0, "delta_E": 0.08}
SIGMA = 1e-3  # m, on x1 and x2
T_END = 6.0  # s

RECIPE = """# SYNTHETIC long trace written by benchmarks/long_trace.py ({rows} rows)
title = "Long synthetic crawl trace ({rows} rows)"

[fit]
starts = 4
seed = 0
profile = {profile}

[free.k_E_hot]
init = 10.0
lower = 0.5
upper = 100.0

[free.k_C_hot]
init = 10.0
lower = 0.5
upper = 100.0

[free.delta_E]
init = 0.1
lower = 0.001
upper = 0.5

[[experiment]]
name = "synthetic"
model = "crawl"
preset = "paper"
t_end = {t_end!r}

[[measurement]]
type = "trace"
label = "synthetic crawl positions"
file = "{csv}"
columns = ["x1", "x2"]
"""


def make(folder: str, rows: int) -> Path:
    """Write the trace of `rows` samples and its two recipes into `folder`; return the
    recipe with profiles."""
    import caterjax as cj
    from caterjax.io.files import atomic_path

    model = cj.CrawlModel(n_segments=2, activation="instant")
    params = cj.CrawlParams().replace(**TRUTH)
    traj = cj.simulate(model, params, T_END, model.default_dt, dtype="float64")
    t = np.linspace(0.0, T_END, rows)
    q = np.asarray(traj.q)
    noise = np.random.default_rng(1).normal(0.0, SIGMA, size=(rows, 2))
    x = [np.interp(t, np.asarray(traj.t), q[:, i]) + noise[:, i] for i in range(2)]
    data = np.column_stack([t, x[0], x[1], np.full(rows, SIGMA), np.full(rows, SIGMA)])
    out = Path(folder)
    out.mkdir(parents=True, exist_ok=True)
    csv = out / f"rows_{rows}.csv"
    with atomic_path(csv) as tmp, open(tmp, "w") as f:
        f.write("# SYNTHETIC: benchmarks/long_trace.py\n")
        f.write("t [s],x1 [m],x2 [m],sigma_x1 [m],sigma_x2 [m]\n")
        np.savetxt(f, data, delimiter=",", fmt="%.17g")
    for profile, suffix in (("true", ""), ("false", "_noprof")):
        text = RECIPE.format(rows=rows, profile=profile, t_end=T_END, csv=csv.name)
        (out / f"rows_{rows}{suffix}.toml").write_text(text)
    return out / f"rows_{rows}.toml"


def _timed(times: dict, name: str, fn, *args, **kwargs):
    start = time.perf_counter()
    value = fn(*args, **kwargs)
    times.setdefault(name, []).append(time.perf_counter() - start)
    return value


def _wrapped(times: dict, name: str, fn):
    """fn, its wall time added to times[name] at each call (summed within one fit)."""

    def timed(*args, **kwargs):
        start = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            times[name][-1] += time.perf_counter() - start

    return timed


# the steps of identify() that are timed inside it (names of caterjax.inference.identify)
INSIDE = {
    "minimize": "fit: optimiser",
    "profile": "fit: profiles",
    "residual_table": "fit: residual table",
    "analyse": "fit: Gauss-Newton",
    "numerical_error": "fit: step error",
}


def time_fit(recipe: str, repeats: int = 1) -> dict:
    """Wall time (s) of each step of `caterjax fit` on `recipe`: name -> one value per
    repeat. Each repeat loads the recipe afresh (a new problem: its programs compile
    again; the compilation cache is off), so every repeat is a cold fit."""
    import threading

    import jax.monitoring

    from caterjax.inference import identify as fitting
    from caterjax.io.files import write_json
    from caterjax.io.recipe import load_recipe
    from caterjax.report.fit_figures import plot_correlation, plot_fit, plot_residuals
    from caterjax.report.fit_report import result_document

    path = Path(recipe)
    out = path.parent / f"out_{path.stem.removeprefix('rows_')}"
    out.mkdir(exist_ok=True)
    times: dict = {}
    main = threading.main_thread()

    def compiled(event, duration, **kwargs):
        # XLA's compilation on the main thread (the figures' program compiles on
        # a thread beside the fit: `CompiledAhead`)
        if (
            event.endswith("backend_compile_duration")
            and threading.current_thread() is main
        ):
            times["fit: XLA compilation (in the above)"][-1] += duration

    jax.monitoring.register_event_duration_secs_listener(compiled)
    for name, label in INSIDE.items():
        setattr(fitting, name, _wrapped(times, label, getattr(fitting, name)))
    for _ in range(repeats):
        for label in [*INSIDE.values(), "fit: XLA compilation (in the above)"]:
            times.setdefault(label, []).append(0.0)
        problem, settings, doc = _timed(times, "load", load_recipe, recipe)
        quiet = dataclasses.replace(settings, progress=False)
        result = _timed(times, "fit (identify)", fitting.identify, problem, quiet)
        document = _timed(
            times, "document", result_document, recipe, "t", problem, settings, result
        )
        _timed(times, "result.json", write_json, out / "result.json", document)
        fitted = result.problem or problem
        _timed(times, "fit.png", plot_fit, fitted, result, out / "fit.png")
        _timed(times, "residuals.png", plot_residuals, result, out / "residuals.png")
        _timed(times, "correlation.png", plot_correlation, result, out / "correlation.png")
    size = (out / "result.json").stat().st_size
    print(f"{recipe}: {repeats} repeat(s), result.json {size / 1e6:.1f} MB")
    order = ["load", "fit (identify)", *INSIDE.values()]
    order += ["fit: XLA compilation (in the above)", "document", "result.json"]
    order += ["fit.png", "residuals.png", "correlation.png"]
    for name in order:
        values = ", ".join(f"{v:.2f}" for v in times[name])
        print(f"  {name:38s} median {np.median(times[name]):8.2f} s  ({values})")
    return times


if __name__ == "__main__":
    if len(sys.argv) >= 4 and sys.argv[1] == "make":
        for n in sys.argv[3:]:
            print(make(sys.argv[2], int(n)))
    elif len(sys.argv) in (3, 4) and sys.argv[1] == "time":
        time_fit(sys.argv[2], int(sys.argv[3]) if len(sys.argv) == 4 else 1)
    else:
        sys.exit(__doc__)
