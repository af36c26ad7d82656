"""Parameters of the planar body (docs/planar.md).

The link elements, stroke stops and smoothing scales are LinkParams' (shared with
CrawlParams, the same names); the lift
tendon's thermal coil uses the L_ prefix as in LiftParams. In thermal activation the
element stiffnesses come from the coil geometry and G_M, G_A, and the k_*_cold, k_*_hot
fields are unused. phase_1 ... phase_12 are the durations of the programme's phases in
seconds (0, the default: the duration the programme gives; t_phase scales the whole
programme: phase k lasts t_phase * phase_k), so every phase duration is a parameter
that can be fitted, swept or differentiated.
"""

from __future__ import annotations

from ..links import LinkParams
from ..parameters import (
    G_GRAVITY,
    NITICU,
    NONNEG,
    NONPOS,
    POSITIVE,
    coil_field,
    param,
    parameters,
)

_M = 0.2  # kg, default segment mass (Table 2)
MAX_PHASES = 12  # programme phases with a duration parameter each (phase_1..phase_12)
PHASE_NAMES = tuple(f"phase_{k}" for k in range(1, MAX_PHASES + 1))


def _phase(k: int):
    doc = f"duration of programme phase {k}; 0: the programme's"
    return param(0.0, "s", NONNEG, doc, scale=1.0)


@parameters
class PlanarParams(LinkParams):
    """Planar body parameters (SI units; temperatures in degC); the link elements,
    stroke stops and smoothing scales are LinkParams'."""

    element_prefixes = ("E_", "C_", "L_")

    m: float = param(_M, "kg", POSITIVE, "segment mass (Table 2)", per_segment=True)
    length: float = param(0.15, "m", POSITIVE, "segment length (box, along the body)")
    height: float = param(0.02, "m", POSITIVE, "segment height (box)")
    gap: float = param(0.25, "m", POSITIVE, "rest distance of the low attachment points")
    h_a: float = param(
        0.0, "m", NONNEG, "height of the crawl attachments above the bottom", scale=0.01
    )
    I_cm: float = param(
        0.0,
        "kg m^2",
        NONNEG,
        "inertia about the centre of mass; 0: m (L^2 + H^2) / 12",
        scale=_M * (0.15**2 + 0.02**2) / 12,  # the default box's
    )
    mu: float = param(0.1, "", NONNEG, "floor friction coefficient (= crawl mu_off)")
    F_mag: float = param(
        9.0 * _M * G_GRAVITY, "N", NONNEG, "magnet pull when on; 9 m g = crawl mu_on 1.0"
    )
    k_L_cold: float = param(0.1, "N/m", NONNEG, "lift tendon stiffness, cold")
    k_L_hot: float = param(300.0, "N/m", NONNEG, "lift tendon stiffness, hot; to identify")
    delta_L: float = param(-0.05, "m", NONPOS, "lift tendon free stroke (contracts)")
    R_t: float = param(0.02, "m", POSITIVE, "lift tendon moment arm (radius of the tops)")
    s_t: float = param(1e-3, "m", POSITIVE, "smoothing length of the tendon's slack")
    b_r: float = param(
        0.033, "N m s/rad", NONNEG, "rolling damping on each link's relative rotation"
    )
    k_n: float = param(1e4, "N/m", POSITIVE, "floor stiffness per corner")
    s_n: float = param(1e-4, "m", POSITIVE, "floor smoothing length")
    c_n: float = param(40.0, "N s/m", NONNEG, "floor damping per corner")
    # a factor, not a time: phase k lasts t_phase * d_k seconds, d_k (s) its phase_k
    # or the file's duration (until 2026-12-25 its unit read "s", so that phase_3 = 4.5
    # s with t_phase = 2 "s" lasted 9 s, no product of the two units)
    t_phase: float = param(
        1.0, "-", POSITIVE, "programme time factor: scales every phase's duration"
    )
    phase_1: float = _phase(1)
    phase_2: float = _phase(2)
    phase_3: float = _phase(3)
    phase_4: float = _phase(4)
    phase_5: float = _phase(5)
    phase_6: float = _phase(6)
    phase_7: float = _phase(7)
    phase_8: float = _phase(8)
    phase_9: float = _phase(9)
    phase_10: float = _phase(10)
    phase_11: float = _phase(11)
    phase_12: float = _phase(12)
    L_d: float = coil_field(NITICU, "d", "lift tendon (NiTiCu)")
    L_D_o: float = coil_field(NITICU, "D_o", "lift tendon (NiTiCu)")
    L_n_c: float = coil_field(NITICU, "n_c", "lift tendon (NiTiCu)")
    L_T_tr: float = coil_field(NITICU, "T_tr", "lift tendon (NiTiCu)")

    def phase_durations(self) -> tuple:
        """(phase_1, ..., phase_12): durations of the programme's phases, s (0: the
        programme's own)."""
        return tuple(getattr(self, name) for name in PHASE_NAMES)
