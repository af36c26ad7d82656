"""The fit's terminal report (caterjax/report/fit_report.py): the residual table."""

from __future__ import annotations

import types

import numpy as np

from caterjax.report.fit_report import residual_lines


def _result(*rows):
    return types.SimpleNamespace(residuals=list(rows), downweighted=[], chi2=1.0, dof=1)


def _point(z):
    return {"label": "p", "data": [0.5], "model": [0.6], "sigma": [0.01], "normalized": [z]}


def test_residuals_fixed_point_then_exponent_in_seven_characters():
    """Until 2026-12-22 a z of 1.8e90 printed as a 91-digit fixed-point number."""
    lines = residual_lines(_result(_point(-3.14159), _point(1.7858e90)))
    assert lines[1].endswith("  -3.14") and lines[2].endswith("1.8e+90")
    assert len(lines[1]) == len(lines[2])


def test_trace_rms_skips_missing_cells_and_does_not_overflow():
    trace = {"label": "trace", "normalized": np.array([3.0, np.nan, -4.0])}
    assert residual_lines(_result(trace))[1].endswith("rms 3.54")  # sqrt(25 / 2)
    trace["normalized"] = np.array([1e200, -1e200])
    assert residual_lines(_result(trace))[1].endswith("rms 1.0e+200")
