"""The models: physics as pure functions behind one protocol, and their registry.

Adding a model: one module (or subpackage) implementing `Model`, and one `register`
line below (docs/architecture.md). The registry's look-ups are here too
(`caterjax.models.get("planar")`, `names()`, `build(...)`, `unregister(name)`).
"""

from .crawl import CrawlModel, CrawlParams
from .gait import Gait, wave_gait
from .lift import LiftModel, LiftParams, lift_params
from .planar import PlanarModel, PlanarParams, Programme
from .protocol import ACTIVATIONS, GradCase, Line, MetricInfo, Model, Panel, Scene, Spring
from .registry import build, get, names, register, unregister
from .state import State
from .trajectory import Trajectory

register(CrawlModel)
register(LiftModel)
register(PlanarModel)

__all__ = [
    "ACTIVATIONS",
    "CrawlModel",
    "CrawlParams",
    "Gait",
    "GradCase",
    "LiftModel",
    "LiftParams",
    "Line",
    "MetricInfo",
    "Model",
    "Panel",
    "PlanarModel",
    "PlanarParams",
    "Programme",
    "Scene",
    "Spring",
    "State",
    "Trajectory",
    "build",
    "get",
    "lift_params",
    "names",
    "register",
    "unregister",
    "wave_gait",
]
