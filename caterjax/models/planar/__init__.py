"""The planar body: n >= 2 rigid segments in the x-z plane that crawl, lift and roll."""

from .model import PlanarModel, inertia
from .params import MAX_PHASES, PHASE_NAMES, PlanarParams
from .programme import Phase, Programme, lift_phases, phase, roll_programme, wave_programme

__all__ = [
    "MAX_PHASES",
    "PHASE_NAMES",
    "Phase",
    "PlanarModel",
    "PlanarParams",
    "Programme",
    "inertia",
    "lift_phases",
    "phase",
    "roll_programme",
    "wave_programme",
]
