"""cli.signals: an interrupt Python dropped (raised in a garbage-collection callback,
as JAX registers one) stops the command at its next progress report, quietly."""

from __future__ import annotations

import gc
import signal
import sys
from pathlib import Path

import pytest

from caterjax.cli.common import report_progress
from caterjax.cli.main import main
from caterjax.cli.signals import raise_pending, signals_raise
from caterjax.errors import Terminated

ROOT = Path(__file__).resolve().parents[1]


def _dropped(kind=KeyboardInterrupt):
    """Run a garbage collection whose callback raises `kind`, as a signal handler
    running inside it does: Python drops the exception (sys.unraisablehook)."""
    fired = []

    def callback(phase, info):
        if phase == "start" and not fired:
            fired.append(True)
            raise kind

    gc.callbacks.append(callback)
    try:
        gc.collect()
    finally:
        gc.callbacks.remove(callback)
    assert fired


def _recording(monkeypatch) -> list:
    """sys.unraisablehook replaced by one recording the exceptions' types."""
    seen = []
    monkeypatch.setattr(sys, "unraisablehook", lambda u: seen.append(u.exc_type))
    return seen


def test_a_dropped_interrupt_is_raised_at_the_next_progress_report(monkeypatch, capsys):
    seen = _recording(monkeypatch)
    with signals_raise():
        _dropped()
        assert seen == [] and capsys.readouterr().err == ""  # no "Exception ignored"
        with pytest.raises(KeyboardInterrupt):
            report_progress("chunk 1 of 2")
        report_progress("stopping")  # once: the report of the stop itself goes on
    assert capsys.readouterr().err == "stopping\n"


def test_a_dropped_sigterm_is_raised_as_sigterm():
    with signals_raise():
        _dropped(Terminated)
        with pytest.raises(Terminated):
            raise_pending()


def test_outside_a_command_drops_are_python_s_and_hooks_are_restored(monkeypatch):
    seen = _recording(monkeypatch)
    hook, handler = sys.unraisablehook, signal.getsignal(signal.SIGTERM)
    with signals_raise():
        assert sys.unraisablehook is not hook
        assert signal.getsignal(signal.SIGTERM) is not handler
    assert sys.unraisablehook is hook and signal.getsignal(signal.SIGTERM) is handler
    _dropped()
    raise_pending()  # nothing remembered
    assert seen == [KeyboardInterrupt]  # the previous hook's to report


def test_other_unraisable_errors_still_reach_the_previous_hook(monkeypatch):
    seen = _recording(monkeypatch)
    with signals_raise():
        _dropped(ValueError)
        raise_pending()
    assert seen == [ValueError]


def test_a_fit_interrupted_inside_a_gc_callback_stops_with_status_130(
    monkeypatch, tmp_path, capsys
):
    """Until 2026-12-25 the fit went on: Python printed the dropped KeyboardInterrupt's
    traceback and the command ran to its end."""

    def identify(problem, settings):
        _dropped()
        settings.progress("start 1 of 4: iteration 1")
        raise AssertionError("the fit went on after the interrupt")

    monkeypatch.setattr("caterjax.inference.identify.identify", identify)
    out = tmp_path / "o"
    recipe = ROOT / "fit" / "prototype_lift.toml"
    assert main(["fit", str(recipe), "--out", str(out)]) == 130
    err = capsys.readouterr().err
    assert err.strip() == "caterjax: interrupted" and not out.exists()
