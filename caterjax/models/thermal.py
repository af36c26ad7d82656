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

from .protocol import MetricInfo
from .smoothing import sigmoid

# K: how far below ambient an element's temperature may go. Joule heating and
# convection to ambient cannot cool it below T_amb; a stable step undershoots by a small
# fraction of P_el / G where the heater switches (1e-3 K at h G / C = 1.98), and past
# the explicit heating's stability limit (h G / C > 2 with ARS(2,2,2)) the temperature
# runs away downwards, which an upper limit alone does not see.
BELOW_AMBIENT = 1.0
TEMPERATURE_LIMIT = 400.0  # degC: above it a NiTi spring loses its shape setting
# The activation at T = T_tr (sigmoid(0)): an element whose activation never reaches it
# never got to its transition temperature, and a heater signal above it is "on".
TRANSITION = 0.5
HOT_SPRING = "its hot stiffness and stroke"  # what a switched spring gives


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


def peak_activation(heat, act):
    """() the largest activation (over the saved samples, axis 0) of the least
    activated element whose heater was on (heat > TRANSITION at a saved sample), or of
    the most activated element when none was heated (a programme's idle lift tendon);
    heat and act (N+1, k), signals and activations of k elements. Below TRANSITION, a
    heated element never reached its transition temperature (`transition_reached`)."""
    heated = jnp.max(heat, axis=0) > TRANSITION
    peaks = jnp.max(act, axis=0)
    coldest = jnp.min(jnp.where(heated, peaks, jnp.inf))
    return jnp.where(jnp.any(heated), coldest, jnp.max(peaks))


def transition_reached(heat, act):
    """() bool: every element whose heater was on (heat > TRANSITION at a saved sample)
    reached its transition temperature at a saved sample (act >= TRANSITION); heat and
    act (N+1, k) as for `peak_activation`. An element never heated is not expected to."""
    heated = jnp.max(heat, axis=0) > TRANSITION
    reached = jnp.max(act, axis=0) >= TRANSITION
    return jnp.all(reached | ~heated)


def transition_note(what: str, prefix: str, longer: str, effect: str, peak=None) -> str:
    """The note of a False `transition_reached` flag: `what` ("an expander (E_)")
    names the elements, `prefix` their parameters' prefix ("E_"), `longer` how to heat
    them longer ("a longer t_phase"), `effect` what the element then does not give
    ("its hot stiffness and stroke"); `peak` (a number, from one run's
    `peak_activation`) is shown when given. Found 2026-12-25: a thermal crawl of the
    paper preset moved 1.7e-13 m in 6 s, its expanders never warming past 23 degC
    (E_T_tr = 90 degC, time constant C / G about 74 s against 1 s phases), and nothing
    said so."""
    shown = "" if peak is None else f" (its largest activation {float(peak):.3f})"
    return (
        f"{what} was heated but never reached its transition temperature"
        f" {prefix}T_tr{shown}: it never switched (activation below {TRANSITION}) to"
        f" {effect}; heat it longer ({longer}), raise V, or lower R_s or {prefix}T_tr"
    )


def transition_metrics(signals: dict, named: tuple, heater: str = "heat_{}"):
    """(values, flags) of a thermal run's elements: values "peak_activation_<k>"
    (`peak_activation`), flags "transition_<k>" (`transition_reached`) for each (k,
    name) of `named` (("E", "an expander"), ...), from the trajectory's signals
    "a_<k>" (activations) and heater.format(k) (heater signals), each (N+1, n)."""
    values, flags = {}, {}
    for k, _ in named:
        act, heat = signals[f"a_{k}"], signals[heater.format(k)]
        values[f"peak_activation_{k}"] = peak_activation(heat, act)
        flags[f"transition_{k}"] = transition_reached(heat, act)
    return values, flags


def transition_levels(params, named: tuple) -> tuple:
    """((T_tr, label), ...) of the elements `named` ((prefix, name) pairs), degC, one
    per distinct temperature ("C_T_tr = L_T_tr = 65 °C"), for a temperature panel's
    reference lines: a figure shows how far a spring that never
    switched stayed below its transition (the paper crawl's expander: 23 of 90 degC)."""
    # elements at the same temperature share one line and one legend entry: the
    # planar body's contractor and lift spring (65 degC each) were two entries, the
    # same black dashes, for one line (until 2026-12-25)
    levels: dict[float, list[str]] = {}
    for k, _ in named:
        levels.setdefault(float(getattr(params, f"{k}_T_tr")), []).append(f"{k}_T_tr")
    return tuple((T, f"{' = '.join(names)} = {T:g} °C") for T, names in levels.items())


def transition_info(named: tuple) -> dict:
    """The `MetricInfo`s of `transition_metrics`' values; named: (prefix, "an
    expander") pairs."""
    return {
        f"peak_activation_{k}": MetricInfo("", f"peak activation, {what.split()[-1]}s")
        for k, what in named
    }


def transition_notes(
    named: tuple, longer: str, values: dict | None, effect: str = HOT_SPRING
) -> dict:
    """The flag notes of `transition_metrics`' flags (`transition_note`); named:
    (prefix, "an expander") pairs; values: one run's metrics, or None."""
    return {
        f"transition_{k}": transition_note(
            f"{what} ({k}_)",
            f"{k}_",
            longer,
            effect,
            None if values is None else values[f"peak_activation_{k}"],
        )
        for k, what in named
    }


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
