"""Parameters of the links between neighbouring segments, shared by the crawl chain and
the planar body (docs/model.md sections 3 and 6.1): the expander and contractor
springs (instant stiffnesses, free strokes, coil geometry for thermal activation), the
link damping, the stroke stops (model version 2) and the smoothing scales.

Defaults are the paper's Table 2 where it gives a value.
"""

from __future__ import annotations

import dataclasses

from .parameters import (
    NEGATIVE,
    NITI,
    NITICU,
    NONNEG,
    NONPOS,
    POSITIVE,
    ThermalParams,
    coil_field,
    param,
)


@dataclasses.dataclass(frozen=True)
class LinkParams(ThermalParams):
    """Link elements, stroke stops and smoothing scales (SI units)."""

    k_E_cold: float = param(0.1, "N/m", NONNEG, "expander stiffness, cold (Table 2, k2)")
    k_C_cold: float = param(0.1, "N/m", NONNEG, "contractor stiffness, cold (Table 2, k1)")
    k_E_hot: float = param(10.0, "N/m", NONNEG, "expander stiffness, hot; to be identified")
    k_C_hot: float = param(10.0, "N/m", NONNEG, "contractor stiffness, hot; to identify")
    delta_E: float = param(0.10, "m", NONNEG, "expander free stroke (pushes apart)")
    delta_C: float = param(
        0.0, "m", NONPOS, "contractor free stroke (pulls together)", scale=0.01
    )
    b: float = param(0.001, "N s/m", NONNEG, "link damping (Table 2, b_crawling)")
    e_max: float = param(0.50, "m", POSITIVE, "largest link extension (stroke stop)")
    e_min: float = param(-0.20, "m", NEGATIVE, "largest link compression (segments touch)")
    k_s: float = param(1e3, "N/m", POSITIVE, "stroke stop stiffness")
    s_s: float = param(1e-3, "m", POSITIVE, "stroke stop smoothing length")
    c_s: float = param(20.0, "N s/m", POSITIVE, "stroke stop damping")
    w: float = param(0.02, "s", POSITIVE, "width of the smoothed on/off signals")
    v_s: float = param(1e-3, "m/s", POSITIVE, "velocity scale of the smoothed Coulomb sign")
    E_d: float = coil_field(NITI, "d", "expander (NiTi)")
    E_D_o: float = coil_field(NITI, "D_o", "expander (NiTi)")
    E_n_c: float = coil_field(NITI, "n_c", "expander (NiTi)")
    E_T_tr: float = coil_field(NITI, "T_tr", "expander (NiTi)")
    C_d: float = coil_field(NITICU, "d", "contractor (NiTiCu)")
    C_D_o: float = coil_field(NITICU, "D_o", "contractor (NiTiCu)")
    C_n_c: float = coil_field(NITICU, "n_c", "contractor (NiTiCu)")
    C_T_tr: float = coil_field(NITICU, "T_tr", "contractor (NiTiCu)")
