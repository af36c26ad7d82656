"""The links' stroke limits: two smooth hard stops per link (docs/model.md 3.3).

A link cannot stretch or compress without bound: the springs reach their maximum
deformation and the segments touch. The stops have the form of the lift's floor: a
softplus spring of stiffness k_s and smoothing length s_s beyond e_min and e_max, with
damping c_s while engaged. They are explicit (omega = sqrt(2 k_s / m) = 100 rad/s at
the defaults, well resolved by the default step) and, at the defaults, a safety net:
they change the 6 s default crawl by less than 1e-9 m.
"""

from __future__ import annotations

from ..smoothing import sigmoid, softplus_sigmoid


def stop_contact(e, params):
    """Engagement of the two stroke stops of links with extension e (m): each term is
    ~1 beyond its stop, ~0 inside (width s_s). Returns (compression side, extension)."""
    return (
        sigmoid((params.e_min - e) / params.s_s),
        sigmoid((e - params.e_max) / params.s_s),
    )


def stop_force(e, de, params):
    """Force (N) of the smooth stroke stops on links with extension e (m) and rate de
    (m/s), pushing the segments apart (positive) at e_min and together at e_max:

        k_s s_s [sp((e_min - e)/s_s) - sp((e - e_max)/s_s)] - c_s de [contact terms]

    Each stop's softplus and sigmoid come from one exponential (`softplus_sigmoid`):
    this runs twice per step on every link.
    """
    s = params.s_s
    sp_lo, sg_lo = softplus_sigmoid((params.e_min - e) / s)
    sp_hi, sg_hi = softplus_sigmoid((e - params.e_max) / s)
    return params.k_s * s * (sp_lo - sp_hi) - params.c_s * de * (sg_lo + sg_hi)
