"""Thermal SMA activation: a lumped Joule-heated coil per element (docs/model.md).

Beyond the paper, whose model switches force on instantly: this is what makes the
prototype's lift take 4.64 s where the instant model takes 0.93 s. One temperature state
T (degC) per element:

    (C + m_w L_lat da/dT) dT/dt = P_el h(t) - G (T - T_amb),   a = sigmoid((T - T_tr)/w_T)

Elements are named by their parameter prefix: "E_" expander, "C_" contractor, "L_" lift.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import jax.numpy as jnp

from .smoothing import sigmoid

# K: how far below ambient an element's temperature may go. Joule heating and
# convection to ambient cannot cool it below T_amb; a stable step undershoots by a small
# fraction of P_el / G where the heater switches (1e-3 K at h G / C = 1.98), and past
# the explicit heating's stability limit (h G / C > 2 with ARS(2,2,2)) the temperature
# runs away downwards, which an upper limit alone does not see.
BELOW_AMBIENT = 1.0
TEMPERATURE_LIMIT = 400.0  # degC: above it a NiTi spring loses its shape setting


def temperatures_physical(params, T):
    """() bool: every temperature T (degC) at most TEMPERATURE_LIMIT and at least
    T_amb - BELOW_AMBIENT (the models' "temperature" check)."""
    temperatures = jnp.asarray(T)
    low = params.T_amb - BELOW_AMBIENT
    return jnp.all((temperatures <= TEMPERATURE_LIMIT) & (temperatures >= low))


def temperature_note(what: str) -> str:
    """The "temperature" check's note, `what` naming the elements ("an element"): each
    way to fail it with its own cause (until 2026-12-25 "use a smaller dt" followed
    both, and a spring overheated by 13 V was told to take a smaller step)."""
    return (
        f"{what} exceeded {TEMPERATURE_LIMIT:.0f} degC (too much heating for a NiTi"
        " spring, which loses its shape setting above it: less power or a shorter"
        f" heating) or fell more than {BELOW_AMBIENT:.0f} K below ambient (a step too"
        " large for the heating's time constant C / G: use a smaller dt)"
    )


class Coil(NamedTuple):
    """Derived properties of one coil spring (SI units)."""

    m_w: float  # wire mass, kg
    C: float  # heat capacity, J/K
    G: float  # convective conductance to ambient, W/K
    P_el: float  # electrical power at full heater signal, W
    k_cold: float  # stiffness with G_M, N/m
    k_hot: float  # stiffness with G_A, N/m


def coil(params, prefix: str) -> Coil:
    """Coil geometry -> mass, heat capacity, conductance, Joule power and stiffness."""
    d = getattr(params, prefix + "d")
    n_c = getattr(params, prefix + "n_c")
    D = getattr(params, prefix + "D_o") - d  # mean coil diameter
    L_w = math.pi * D * n_c  # wire length
    A = math.pi * d**2 / 4  # wire cross-section
    m_w = params.rho * A * L_w
    R_w = params.rho_e * L_w / A
    spring = d**4 / (8 * D**3 * n_c)  # k = G_shear d^4 / (8 D^3 n_c)
    return Coil(
        m_w=m_w,
        C=m_w * params.c_p,
        G=params.h_c * math.pi * d * L_w,
        P_el=params.V**2 * R_w / (R_w + params.R_s) ** 2,
        k_cold=params.G_M * spring,
        k_hot=params.G_A * spring,
    )


def activation(params, prefix: str, T):
    """Austenite fraction a = sigmoid((T - T_tr)/w_T) in [0, 1]; T in degC."""
    return sigmoid((T - getattr(params, prefix + "T_tr")) / params.w_T)


def temperature_rate(params, prefix: str, T, heater):
    """dT/dt in K/s for element temperatures T (degC) under heater signals in [0, 1].

    The latent heat of the transformation enters as an apparent heat capacity
    m_w L_lat da/dT, with da/dT = a (1 - a) / w_T.
    """
    c = coil(params, prefix)
    a = activation(params, prefix, T)
    capacity = c.C + c.m_w * params.L_lat * a * (1 - a) / params.w_T
    return (c.P_el * heater - c.G * (T - params.T_amb)) / capacity


def stiffness(params, prefix: str, a):
    """k(a) = k_cold + a (k_hot - k_cold) from the coil geometry, N/m."""
    c = coil(params, prefix)
    return c.k_cold + a * (c.k_hot - c.k_cold)


def initial_temperature(params, n_T: int, batch: tuple, dtype):
    """All elements start at ambient temperature: shape (n_T, *batch), degC."""
    return jnp.zeros((n_T, *batch), dtype) + jnp.asarray(params.T_amb, dtype)
