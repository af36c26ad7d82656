"""Fixed-step IMEX integrators over any model of the protocol."""

from .ars222 import ARS222
from .imex_euler import IMEXEuler
from .integrate import (
    SCHEMES,
    check_run,
    refine_to_tol,
    simulate,
    simulate_batch,
    simulate_batch_to_tol,
)

__all__ = [
    "ARS222",
    "IMEXEuler",
    "SCHEMES",
    "check_run",
    "simulate",
    "simulate_batch",
    "simulate_batch_to_tol",
    "refine_to_tol",
]
