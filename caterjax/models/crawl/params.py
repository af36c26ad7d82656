"""Parameters of the crawl chain (docs/model.md, sections 3 and 6.1).

Defaults are the paper's Table 2 where it gives a value. In thermal activation the
stiffnesses come from the coil geometry (E_*, C_*) and G_M, G_A, and the k_* fields are
unused.
"""

from __future__ import annotations

from ..links import LinkParams
from ..parameters import NONNEG, POSITIVE, param, parameters


@parameters
class CrawlParams(LinkParams):
    """Crawl chain parameters (SI units; temperatures in degC); the link elements,
    stroke stops and smoothing scales are LinkParams'."""

    element_prefixes = ("E_", "C_")

    m: float = param(0.2, "kg", POSITIVE, "segment mass (Table 2)", per_segment=True)
    mu_off: float = param(0.1, "", NONNEG, "friction, magnet off (Table 2, mu1)")
    mu_on: float = param(1.0, "", NONNEG, "friction, magnet on (Table 2, mu2)")
    t_phase: float = param(1.0, "s", POSITIVE, "gait time unit: one default phase")
