"""Parameters of the crawl chain (docs/model.md, sections 3 and 6.1).

Defaults are the paper's Table 2 where it gives a value. In thermal activation the
stiffnesses come from the coil geometry (E_*, C_*) and G_M, G_A, and the k_* fields are
unused.
"""

from __future__ import annotations

from ..parameters import (
    NEGATIVE,
    NITI,
    NITICU,
    NONNEG,
    NONPOS,
    POSITIVE,
    ThermalParams,
    coil_field,
    param,
    parameters,
)


@parameters
class CrawlParams(ThermalParams):
    """Crawl chain parameters (SI units; temperatures in degC)."""

    element_prefixes = ("E_", "C_")

    m: float = param(0.2, "kg", POSITIVE, "segment mass (Table 2)", per_segment=True)
    mu_off: float = param(0.1, "", NONNEG, "friction, magnet off (Table 2, mu1)")
    mu_on: float = param(1.0, "", NONNEG, "friction, magnet on (Table 2, mu2)")
    k_E_cold: float = param(0.1, "N/m", NONNEG, "expander stiffness, cold (Table 2, k2)")
    k_C_cold: float = param(0.1, "N/m", NONNEG, "contractor stiffness, cold (Table 2, k1)")
    k_E_hot: float = param(10.0, "N/m", NONNEG, "expander stiffness, hot; to be identified")
    k_C_hot: float = param(10.0, "N/m", NONNEG, "contractor stiffness, hot; to identify")
    delta_E: float = param(0.10, "m", NONNEG, "expander free stroke (pushes apart)")
    delta_C: float = param(0.0, "m", NONPOS, "contractor free stroke (pulls together)")
    b: float = param(0.001, "N s/m", NONNEG, "link damping (Table 2, b_crawling)")
    t_phase: float = param(1.0, "s", POSITIVE, "gait time unit: one default phase")
    w: float = param(0.02, "s", POSITIVE, "width of the smoothed on/off signals")
    v_s: float = param(1e-3, "m/s", POSITIVE, "velocity scale of the smoothed Coulomb sign")
    e_max: float = param(0.50, "m", POSITIVE, "largest link extension (stroke stop)")
    e_min: float = param(-0.20, "m", NEGATIVE, "largest link compression (segments touch)")
    k_s: float = param(1e3, "N/m", POSITIVE, "stroke stop stiffness")
    s_s: float = param(1e-3, "m", POSITIVE, "stroke stop smoothing length")
    c_s: float = param(20.0, "N s/m", POSITIVE, "stroke stop damping")
    E_d: float = coil_field(NITI, "d", "expander (NiTi)")
    E_D_o: float = coil_field(NITI, "D_o", "expander (NiTi)")
    E_n_c: float = coil_field(NITI, "n_c", "expander (NiTi)")
    E_T_tr: float = coil_field(NITI, "T_tr", "expander (NiTi)")
    C_d: float = coil_field(NITICU, "d", "contractor (NiTiCu)")
    C_D_o: float = coil_field(NITICU, "D_o", "contractor (NiTiCu)")
    C_n_c: float = coil_field(NITICU, "n_c", "contractor (NiTiCu)")
    C_T_tr: float = coil_field(NITICU, "T_tr", "contractor (NiTiCu)")
