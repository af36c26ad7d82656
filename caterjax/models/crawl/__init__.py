"""The crawl chain of n >= 2 segments: parameters, dynamics, outputs."""

from .model import CrawlModel, solve_friction
from .params import CrawlParams

__all__ = ["CrawlModel", "CrawlParams", "solve_friction"]
