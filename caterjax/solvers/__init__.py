"""Fixed-step IMEX integrators over any model of the protocol."""

from .ars222 import ARS222
from .exact_flow import ExactFlow
from .imex_euler import IMEXEuler
from .integrate import simulate, simulate_batch
from .run_limits import check_run
from .schemes import SCHEMES
from .tolerance import refine_to_tol, simulate_batch_to_tol, split_over

__all__ = [
    "ARS222",
    "ExactFlow",
    "IMEXEuler",
    "SCHEMES",
    "check_run",
    "simulate",
    "simulate_batch",
    "simulate_batch_to_tol",
    "refine_to_tol",
    "split_over",
]
