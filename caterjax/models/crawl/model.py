"""The crawl chain of n >= 2 segments (docs/model.md section 3; the paper's
eqs 1-6, corrected).

Link l joins segments l and l+1 with extension e_l = x_l - x_{l+1}. Its expander E and
contractor C each push the segments apart with f_J = -k_J(a) (e_l - a delta_J); the
link force F_l = f_E + f_C - b (v_l - v_{l+1}) acts forward on segment l and backward on
l+1 (Newton's third law; the paper's eqs 1-2 apply it with one sign to both masses).
Friction R_i = mu_i(t) m_i g tanh(v_i / v_s) opposes each segment's own velocity (the
paper uses a fixed sign). m_i v_i' = F_i - F_{i-1} - R_i.

For the integrator the friction is the stiff part (slope mu_on g / v_s ~ 1e4 1/s) and
is solved implicitly per segment; springs, damping and heating are the explicit part.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from ...errors import InputError
from .. import thermal
from ..gait import Gait, check_n_segments, wave_gait
from ..parameters import G_GRAVITY, thermal_only
from ..phase_notes import short_phase_note, short_played
from ..protocol import Model, batch_size, check_activation
from ..state import State, check_dtype, like
from .friction_flow import friction_flow
from .outputs import CrawlOutputs
from .params import CrawlParams
from .stops import stop_force

# Iterations for the friction solve u + K tanh(u) = u*: HALLEY_ITERATIONS of Halley's
# method (cubic; one tanh each, as a Newton step) from the lower bound
# max(u*/(1+K), u*-K), then one Newton step. Measured over K in [1e-3, 100] and u* in
# [1e-6, 1e4] (K = step * mu g / v_s ~ 1 at the default step): after 3 Halley steps the
# relative error is <= 1.1e-7 (<= 1.6e-13 for K <= 30), after the Newton step at machine
# precision. Six Newton steps did the same with two more tanh and fused kernels each.
HALLEY_ITERATIONS = 3


def solve_friction(v_hat, h, mu, v_s):
    """Solve v = v_hat - h mu g tanh(v / v_s) per segment (backward-Euler friction).

    Shapes broadcast; h in s. In u = v / v_s and K = h mu g / v_s: u + K tanh u = u*
    (`friction_root`), whose derivatives are the implicit function's, of every order.
    """
    K = h * mu * G_GRAVITY / v_s
    return friction_root(v_hat / v_s, K) * v_s


@jax.custom_jvp
def friction_root(u_star, K):
    """u with u + K tanh(u) = u* (K >= 0; shapes broadcast). Iterations run on the
    magnitude from a lower bound; the last (Newton) step is taken on the signed value
    (the equation is odd in u), at machine precision. Its derivative is defined as the
    implicit function's, du = (du* - tanh(u) dK) / (1 + K sech^2 u), at the root, so
    differentiating that again gives second derivatives too (until 2026-12-24 the
    iterate and the slope were held constant in a final Newton step: right to first
    order only, and jax.hessian of a crawl came out 33 % low), at u* = 0 as well."""
    a = jnp.abs(u_star)
    u = jnp.maximum(a / (1 + K), a - K)
    for _ in range(HALLEY_ITERATIONS):
        th = jnp.tanh(u)
        s = 1 - th * th
        g = u + K * th - a
        dg = 1 + K * s
        # Halley: u - 2 g g' / (2 g'^2 - g g''), g'' = -2 K th s
        u = u - g * dg / (dg * dg + g * K * th * s)
    u = jnp.where(u_star < 0, -u, u)
    th = jnp.tanh(u)
    return u - (u + K * th - u_star) / (1 + K * (1 - th * th))


@friction_root.defjvp
def _friction_root_jvp(primals, tangents):
    u_star, K = primals
    du_star, dK = tangents
    u = friction_root(u_star, K)
    th = jnp.tanh(u)
    return u, (du_star - th * dK) / (1 + K * (1 - th * th))


@dataclasses.dataclass(frozen=True)
class CrawlModel(CrawlOutputs, Model):
    """Static configuration of a crawl simulation (hashable; fixes the compiled program).

    n_segments: number of segments n >= 2 (segment 1 is the front); default the gait's,
        else 2.
    activation: "instant" (heater signal = activation, the paper's model) or "thermal".
    gait: the phase table; default the wave gait for n_segments.
    """

    n_segments: int | None = None
    activation: str = "instant"
    gait: Gait | None = None

    def __post_init__(self):
        if self.n_segments is None:
            # as the planar model infers it from its programme (a gait that is no Gait
            # is refused below)
            n = self.gait.n_segments if isinstance(self.gait, Gait) else 2
        else:
            n = check_n_segments(self.n_segments)
        object.__setattr__(self, "n_segments", n)
        check_activation(self.activation)
        if self.gait is None:
            object.__setattr__(self, "gait", wave_gait(n))
        elif not isinstance(self.gait, Gait):  # an AttributeError until 2026-12-24
            raise InputError(
                f"gait = {self.gait!r} is not allowed: a caterjax.Gait (the default:"
                " caterjax.wave_gait(n_segments)) or None"
            )
        elif self.gait.n_segments != n:
            raise InputError(
                f"gait is for {self.gait.n_segments} segments; allowed: a gait for"
                f" n_segments = {n}"
            )

    name = "crawl"
    description = "the 1-D chain of n >= 2 segments that crawls (paper eqs 1-6)"
    # Largest default step, s. 1e-2 s already keeps the 6 s crawl's final positions
    # within 7e-5 m of Radau, but only steps that resolve the stick-slip transitions
    # keep fit losses smooth in the parameters (docs/model.md "Numerics").
    default_dt = 1e-3
    params_type = CrawlParams
    options = ("n_segments",)
    default_objective = "mean_speed"

    @classmethod
    def presets(cls):
        """paper: Table 2 values, instant activation. prototype: thermal activation
        with Table 1 geometry and strokes delta_E = +0.010 m (the NiTi spring's 10 mm),
        delta_C = -0.010 m (assumed symmetric)."""
        return {
            "paper": (CrawlParams(), "instant"),
            "prototype": (CrawlParams(delta_E=0.010, delta_C=-0.010), "thermal"),
        }

    @classmethod
    def inert_parameters(cls, activation: str) -> set[str]:
        names = cls.params_type.names()
        if activation == "instant":
            return thermal_only(names, CrawlParams.element_prefixes)
        return {n for n in names if n.startswith("k_") and n.endswith(("_cold", "_hot"))}

    @classmethod
    def column_units(cls) -> dict[str, str]:
        return {"x<i>": "m", "v<i>": "m/s", "T_E<i>": "degC", "T_C<i>": "degC"}

    @property
    def n_T(self) -> int:
        return 2 * (self.n_segments - 1) if self.activation == "thermal" else 0

    def columns(self) -> dict[str, list[str]]:
        n = self.n_segments
        return {
            "q": [f"x{i}" for i in range(1, n + 1)],
            "v": [f"v{i}" for i in range(1, n + 1)],
            "T": [f"T_E{i}" for i in range(1, n)] + [f"T_C{i}" for i in range(1, n)]
            if self.n_T
            else [],
        }

    def initial_state(self, params, dtype=None, batch: tuple = ()) -> State:
        dtype = check_dtype(dtype)
        zeros = jnp.zeros((self.n_segments, *batch), dtype)
        T = thermal.initial_temperature(params, self.n_T, batch, dtype)
        return State(zeros, zeros, T)

    def stiffness(self, params, a_E, a_C):
        """(k_E, k_C) in N/m of elements with activations a_E, a_C (same shapes)."""
        if self.activation == "instant":
            k_E = params.k_E_cold + a_E * (params.k_E_hot - params.k_E_cold)
            k_C = params.k_C_cold + a_C * (params.k_C_hot - params.k_C_cold)
            return k_E, k_C
        return thermal.stiffness(params, "E_", a_E), thermal.stiffness(params, "C_", a_C)

    def drive(self, t, params):
        """The gait's signals at t (s): (magnets (n,), heat_E (n-1,), heat_C (n-1,))."""
        return self.gait.channels(t, params.t_phase, params.w)

    def batch_notes(self, params, t_end: float) -> list[tuple[str, np.ndarray]]:
        """A note for the gait's phases played before t_end (s) that are too short for
        the signals' smoothing width w (`phase_notes`): what they switch is smeared
        (until 2026-12-25 only the planar body said so; a crawl at t_phase = 0.05 s
        ran unnoted). Phases of one length (every phase of the wave gait) that are
        short in the same designs share one note."""
        n = batch_size(params)
        relative = np.asarray(self.gait.durations, float)
        dur = relative[:, None] * np.reshape(np.asarray(params.t_phase, float), (1, -1))
        groups: dict = {}
        for k, *values, mask in short_played(
            dur, range(len(relative)), params.w, t_end, n, True
        ):
            groups.setdefault((relative[k], mask.tobytes()), []).append((k, values, mask))
        notes = []
        for phases in groups.values():
            _, (d, peak, w), mask = phases[0]
            numbers = [str(k + 1) for k, _, _ in phases]
            if len(phases) == 1:
                what, them = f"phase {numbers[0]} of the gait", "it"
            elif len(phases) == len(relative):
                what, them = f"each of the gait's {len(phases)} phases", "them"
            else:
                listed = f"{', '.join(numbers[:-1])} and {numbers[-1]}"
                what, them = f"each of the gait's phases {listed}", "them"
            remedy = f"lengthen {them} (t_phase) or give a smaller w"
            note = short_phase_note(what, d[mask], peak[mask], w[mask], remedy)
            notes.append((note, mask))
        return notes

    def _elements(self, d, T, params, ref):
        """Signals, activations and stiffnesses of the elements, shape (n-1, ...)."""
        magnets, heat_E, heat_C = (like(c, ref) for c in d)
        if self.activation == "instant":
            a_E, a_C = heat_E, heat_C
        else:
            T_E, T_C = jnp.split(T, 2)
            a_E = thermal.activation(params, "E_", T_E)
            a_C = thermal.activation(params, "C_", T_C)
        k_E, k_C = self.stiffness(params, a_E, a_C)
        return magnets, heat_E, heat_C, a_E, a_C, k_E, k_C

    def explicit_rates(self, d, state: State, params):
        """Non-stiff part: (link-force acceleration (n,) in m/s^2, dT/dt (n_T,))."""
        _, heat_E, heat_C, a_E, a_C, k_E, k_C = self._elements(d, state.T, params, state.q)
        e = state.q[:-1] - state.q[1:]
        de = state.v[:-1] - state.v[1:]
        force = (
            -k_E * (e - a_E * params.delta_E)
            - k_C * (e - a_C * params.delta_C)
            - params.b * de
            + stop_force(e, de, params)
        )
        none = jnp.zeros_like(force[:1])  # F_0 = F_n = 0
        net = jnp.concatenate([force, none]) - jnp.concatenate([none, force])
        if self.n_T:
            T_E, T_C = jnp.split(state.T, 2)
            T_rate = jnp.concatenate(
                [
                    thermal.temperature_rate(params, "E_", T_E, heat_E),
                    thermal.temperature_rate(params, "C_", T_C, heat_C),
                ]
            )
        else:
            T_rate = state.T
        return net / params.m, T_rate

    def _mu(self, d, params, ref):
        magnets = like(d[0], ref)
        return params.mu_off + (params.mu_on - params.mu_off) * magnets

    def implicit_accel(self, d, q, v, params):
        """Stiff part: friction deceleration -mu_i(t) g tanh(v_i/v_s), shape (n,)."""
        return -self._mu(d, params, v) * G_GRAVITY * jnp.tanh(v / params.v_s)

    def implicit_solve(self, d, q, v_hat, h, params):
        """v with v = v_hat + h * implicit_accel(d, q, v)."""
        return solve_friction(v_hat, h, self._mu(d, params, v_hat), params.v_s)

    has_implicit_flow = True

    def implicit_flow(self, d, q, v, a, h, params):
        """v(h) of v' = a - mu_i(t) g tanh(v_i / v_s) with a frozen (`friction_flow`)."""
        return friction_flow(v, a, h, self._mu(d, params, v), params.v_s)

    def observe(self, t, state: State, params) -> dict:
        """Switching signals and activations at one time (for the trajectory)."""
        magnets, heat_E, heat_C, a_E, a_C, _, _ = self._elements(
            self.drive(t, params), state.T, params, state.q
        )
        return {
            "magnets": magnets,
            "heat_E": heat_E,
            "heat_C": heat_C,
            "a_E": a_E,
            "a_C": a_C,
        }
