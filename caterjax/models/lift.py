"""The lift (rolling) model: paper eqs 7-8 with a smooth floor (MODEL_SPEC section 3).

    I w' = M_max a_L(t) - b_r w - m g R cos(phi) + M_floor(phi, w) - M_mag s_L(t)

The paper's eq 8 prints the damping as b phi / I; the physical term (used here) is
b phi' / I. M_floor is a smooth unilateral floor at phi = 0 and phi = pi, so a whole
trace stays physical: past 90 deg gravity turns the segment over and it lands on its
other side. For the integrator the floor's and rolling damping (linear in w, stiff in
contact: c_f / I ~ 170 1/s) is implicit; moments and heating are explicit.
"""

from __future__ import annotations

import dataclasses
import math

import jax.numpy as jnp

from . import thermal
from .crawl import check_activation
from .parameters import G_GRAVITY, LiftParams
from .smoothing import sigmoid, softplus
from .state import State, like


def heater_signal(t, params):
    """h_L(t) = sigmoid(t/w) - sigmoid((t - t_heat)/w): on from 0 to t_heat."""
    return sigmoid(t / params.w) - sigmoid((t - params.t_heat) / params.w)


def magnet_signal(t, params):
    """s_L(t) = sigmoid((t - t_heat)/w): the return magnet, on once the heater is off."""
    return sigmoid((t - params.t_heat) / params.w)


def _contact(phi, params):
    """Weight of floor contact, ~1 at phi <= 0 or phi >= pi, ~0 between."""
    return sigmoid(-phi / params.phi_s) + sigmoid((phi - math.pi) / params.phi_s)


@dataclasses.dataclass(frozen=True)
class LiftModel:
    """Static configuration of a lift simulation: activation "instant" or "thermal"."""

    activation: str = "instant"

    def __post_init__(self):
        check_activation(self.activation)

    kind = "lift"
    default_dt = 5e-3  # s; time to 90 deg within 6e-5 s of Radau (README "Numerics")
    params_type = LiftParams
    n_segments = 1

    @property
    def n_T(self) -> int:
        return 1 if self.activation == "thermal" else 0

    def columns(self) -> dict[str, list[str]]:
        return {"q": ["phi"], "v": ["omega"], "T": ["T_L"] if self.n_T else []}

    def initial_state(self, params, dtype, batch: tuple = ()) -> State:
        zero = jnp.zeros((1, *batch), dtype)
        return State(
            zero, zero, thermal.initial_temperature(params, self.n_T, batch, dtype)
        )

    def _activation(self, t, T, params, ref):
        """(heater signal, activation), each (1, ...) like the state ref."""
        heat = like(heater_signal(t, params)[None], ref)
        if self.activation == "instant":
            return heat, heat
        return heat, thermal.activation(params, "L_", T)

    def explicit_rates(self, t, state: State, params):
        """(angular acceleration (1,) in rad/s^2 without damping, dT/dt (n_T,))."""
        phi = state.q
        heat, a_L = self._activation(t, state.T, params, phi)
        floor = (
            params.k_f
            * params.phi_s
            * (softplus(-phi / params.phi_s) - softplus((phi - math.pi) / params.phi_s))
        )
        moment = (
            params.M_max * a_L
            - params.m * G_GRAVITY * params.R * jnp.cos(phi)
            + floor
            - params.M_mag * like(magnet_signal(t, params)[None], phi)
        )
        if self.n_T:
            T_rate = thermal.temperature_rate(params, "L_", state.T, heat)
        else:
            T_rate = state.T
        return moment / params.I, T_rate

    def _damping(self, q, params):
        return (params.b_r + params.c_f * _contact(q, params)) / params.I

    def implicit_accel(self, t, q, v, params):
        """Damping: -(b_r + c_f * contact) w / I, rad/s^2."""
        return -self._damping(q, params) * v

    def implicit_solve(self, t, q, v_hat, h, params):
        """w with w = w_hat + h * implicit_accel (linear, closed form)."""
        return v_hat / (1 + h * self._damping(q, params))

    def observe(self, t, state: State, params) -> dict:
        heat, a_L = self._activation(t, state.T, params, state.q)
        return {
            "heater": heat,
            "magnet": like(magnet_signal(t, params)[None], state.q),
            "a_L": a_L,
        }
