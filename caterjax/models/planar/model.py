"""Dynamics of the planar body: n rigid segments in the vertical x-z plane.

One model for crawling, lifting and rolling (docs/planar.md has the equations, the
reductions to the crawl and lift models, and the measured accuracy). In brief:

Segment i (1 = front) has its centre of mass at (x_i, z_i) and angle theta_i
(counter-clockwise, x forward, z up); q = (x_1..x_n, z_1..z_n, theta_1..theta_n), v
the matching (vx, vz, omega). Segments are boxes `length` x `height`. Crawl links act
between the low attachment points of neighbours (section 2's link law with the stroke
limits). The lift tendon of each link runs over the rounded tops (moment arm R_t at
every angle), pulls only, and applies a couple pair; rolling damping b_r acts on the
relative rotation. Only the REAR segment of a link can roll over and land ahead of
where it stood. The floor acts at the four corners of every segment (smooth unilateral
normal force, damping, regularised Coulomb friction); magnets pull each centre of mass
down with F_mag s_i(t), so that mu = 0.1 and F_mag = 9 m g reproduce the crawl's
mu_off = 0.1, mu_on = 1.0.

IMEX split: friction and floor damping are implicit (per segment, a 3x3 Newton solve
whose derivative is the implicit function's, of every order); everything else is
explicit.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from .. import thermal
from ..crawl.stops import stop_force
from ..gait import check_n_segments
from ..parameters import G_GRAVITY, thermal_only
from ..phase_notes import short_phase_note, span
from ..protocol import Model, batch_size, check_activation
from ..smoothing import sigmoid, softplus
from ..state import State, check_dtype, like
from .outputs import PlanarOutputs, corner_offsets
from .params import PHASE_NAMES, PlanarParams
from .programme import Programme, check_programme, wave_programme

# Newton iterations of the per-segment 3x3 implicit solve (until 2026-12-24: 4, then the
# last step re-taken with the true inputs; the same 5 steps, now all on values)
_NEWTON = 5
_EPS_D = 1e-9  # m, regularises |P - Q| (never near 0 within the stroke limits)


def inertia(params):
    """Inertia about each centre of mass, kg m^2 (I_cm, or the box's if I_cm = 0)."""
    box_I = params.m * (params.length**2 + params.height**2) / 12
    return jnp.where(params.I_cm > 0, params.I_cm, box_I)


def _softplus_inv(y):
    return y + jnp.log(-jnp.expm1(-y))


# -- the implicit part's solve, per segment: M (u - u_hat) - h F(u) = 0


def _floor_residual(u, floor, v_hat, h, m, J, mu, v_s):
    """M (u - v_hat) - h F(u) with F the friction and floor damping at the corners:
    three (n, ...) arrays (kg m/s, kg m/s, kg m^2/s). u = (vx, vz, omega) (m/s, rad/s),
    each (n, ...); v_hat (3n, ...); floor = (rx, rz, N, D), each (4, n, ...); h in s."""
    rx, rz, N, D = floor
    wx, wz, wo = jnp.split(v_hat, 3)
    ux, uz, uo = u
    muN = mu * N
    fric = -muN * jnp.tanh((ux - uo * rz) / v_s)
    damp = -D * (uz + uo * rx)
    Fx = jnp.sum(fric, axis=0)
    Fz = jnp.sum(damp, axis=0)
    tau = jnp.sum(rx * damp - rz * fric, axis=0)
    return m * (ux - wx) - h * Fx, m * (uz - wz) - h * Fz, J * (uo - wo) - h * tau


def _floor_jacobian(u, floor, h, m, J, mu, v_s):
    """The residual's exact Jacobian in u, M + h K, symmetric positive definite:
    (a, d, b, e, c) of [[a, 0, d], [0, b, e], [d, e, c]], each (n, ...)."""
    rx, rz, N, D = floor
    ux, _, uo = u
    th = jnp.tanh((ux - uo * rz) / v_s)
    S = mu * N * (1 - th * th) / v_s
    a = m + h * jnp.sum(S, axis=0)
    d = -h * jnp.sum(S * rz, axis=0)
    b = m + h * jnp.sum(D, axis=0)
    e = h * jnp.sum(D * rx, axis=0)
    c = J + h * jnp.sum(D * rx * rx + S * rz * rz, axis=0)
    return a, d, b, e, c


def _adjugate_solve(jac, r):
    """x with [[a, 0, d], [0, b, e], [d, e, c]] x = r, by the adjugate (the matrix is
    positive definite, so det > 0; no pivoting needed)."""
    a, d, b, e, c = jac
    r1, r2, r3 = r
    det = a * (b * c - e * e) - b * d * d
    x1 = ((b * c - e * e) * r1 + e * d * r2 - b * d * r3) / det
    x2 = (e * d * r1 + (a * c - d * d) * r2 - a * e * r3) / det
    x3 = (-b * d * r1 - a * e * r2 + a * b * r3) / det
    return x1, x2, x3


@jax.custom_jvp
def floor_velocity(floor, v_hat, h, m, J, mu, v_s):
    """v = (vx, vz, omega), (3n, ...), with M (v - v_hat) - h F(v) = 0: backward-Euler
    friction and floor damping of every segment (`_floor_residual`; h in s, m in kg,
    J in kg m^2, mu the friction coefficient, v_s in m/s, floor = (rx, rz, N, D) as
    `PlanarModel._floor` makes it: corner offsets (m), normal forces (N), damping
    coefficients (N s/m), each (4, n, ...)).

    Start: the exact solution of the lumped one-contact problem (all friction at the
    load-weighted corner height, damping ignored) by the crawl's monotone scalar Newton;
    then Newton on the 3x3 system, whose matrix M + h K is symmetric positive definite
    (solved by its adjugate). Its derivative is defined as the implicit function's at
    the root, dv = -(dG/dv)^-1 dG with dG the residual's change at fixed v; that rule
    calls this function again, so it differentiates again: derivatives of every order
    (until 2026-12-24 the iterate and the Jacobian were held constant in a final Newton
    step, right at first order only). Every traced quantity the root depends on is an
    argument, or its derivative would be lost."""
    rx, rz, N, D = floor
    wx, wz, wo = jnp.split(v_hat, 3)
    args = (floor, v_hat, h, m, J, mu, v_s)
    muN = mu * N
    A = jnp.sum(muN, axis=0)
    rbar = jnp.sum(muN * rz, axis=0) / jnp.maximum(A, 1e-30)
    # robust start: one contact at height rbar with mass matrix diag(m, I)
    K = h * A * (1 / m + rbar * rbar / J) / v_s
    t_hat = (wx - wo * rbar) / v_s
    mag_t = jnp.abs(t_hat)

    def scalar(_, ut):
        th = jnp.tanh(ut)
        return ut - (ut + K * th - mag_t) / (1 + K * (1 - th * th))

    ut = jax.lax.fori_loop(
        0, 6, scalar, jnp.maximum(mag_t / (1 + K), mag_t - K), unroll=False
    )
    impulse = h * A * jnp.sign(t_hat) * jnp.tanh(ut)
    u0 = (wx - impulse / m, wz, wo + impulse * rbar / J)

    def newton_step(_, u):
        dx = _adjugate_solve(
            _floor_jacobian(u, floor, h, m, J, mu, v_s), _floor_residual(u, *args)
        )
        return tuple(ui - di for ui, di in zip(u, dx, strict=True))

    return jnp.concatenate(jax.lax.fori_loop(0, _NEWTON, newton_step, u0, unroll=False))


@floor_velocity.defjvp
def _floor_velocity_jvp(primals, tangents):
    v = floor_velocity(*primals)  # through the custom rule again: higher orders
    u = tuple(jnp.split(v, 3))
    floor, _, h, m, J, mu, v_s = primals
    _, dG = jax.jvp(lambda *args: _floor_residual(u, *args), primals, tangents)
    dv = _adjugate_solve(_floor_jacobian(u, floor, h, m, J, mu, v_s), dG)
    return v, -jnp.concatenate(dv)


@dataclasses.dataclass(frozen=True)
class PlanarModel(PlanarOutputs, Model):
    """Static configuration of a planar simulation (hashable; fixes the compiled program).

    n_segments: n >= 2 (segment 1 is the front); default the programme's, else 2.
    activation: "instant" or "thermal".
    programme: the phase table (a Programme, or a crawl Gait); default the periodic
    wave gait, lift tendons off.
    """

    n_segments: int | None = None
    activation: str = "instant"
    programme: Programme | None = None

    def __post_init__(self):
        if self.n_segments is None:
            # a programme that is none (a file's name) is refused by check_programme
            n = 2 if self.programme is None else getattr(self.programme, "n_segments", 2)
        else:
            n = check_n_segments(self.n_segments)
        object.__setattr__(self, "n_segments", n)
        check_activation(self.activation)
        if self.programme is None:
            object.__setattr__(self, "programme", wave_programme(n))
        object.__setattr__(self, "programme", check_programme(self.programme, n))

    name = "planar"
    description = "n >= 2 rigid segments in the x-z plane that crawl, lift and roll"
    # s; docs/planar.md "Numerics" (floor omega dt ~ 0.16 / 0.27 for z / theta).
    default_dt = 5e-4
    params_type = PlanarParams
    options = ("n_segments", "programme")
    default_objective = "displacement"
    # the rolled segment's landing errs most between the samples: docs/planar.md 8
    estimate_every_step = True

    @classmethod
    def presets(cls):
        """paper: instant activation (Table 2 values, hot stiffnesses to identify);
        prototype: thermal activation with the Table 1 coils for every element."""
        return {
            "paper": (PlanarParams(), "instant"),
            "prototype": (PlanarParams(delta_E=0.010, delta_C=-0.010), "thermal"),
        }

    @classmethod
    def inert_parameters(cls, activation: str) -> set[str]:
        names = cls.params_type.names()
        if activation == "instant":
            return thermal_only(names, PlanarParams.element_prefixes)
        return {n for n in names if n.startswith("k_") and n.endswith(("_cold", "_hot"))}

    def unused_parameters(self) -> dict[str, str]:
        """The inert ones, and phase_k beyond the programme's phases."""
        n = self.programme.n_phases
        why = f"the programme has {n} phase(s): phase_1 .. phase_{n}"
        if self.programme == wave_programme(self.n_segments):
            # without a programme the user wrote none: say which one runs and how to
            # get more phases (until 2026-12-25 "the programme has 2 phase(s)", of a
            # programme never given)
            phases = ", ".join(
                f"phase_{k} {p.name!r} {p.duration:g} s"
                for k, p in enumerate(self.programme.phases, 1)
            )
            why = (
                "no programme is given, so the run plays the default, the crawl's wave"
                f" gait repeated forever: {n} phases, {phases}; more phases need a"
                ' programme file: --programme FILE.toml, or programme = "FILE.toml" in'
                " a recipe's experiment or a sweep spec, as programmes/README.md describes"
            )
        return {**super().unused_parameters(), **{k: why for k in PHASE_NAMES[n:]}}

    def batch_notes(self, params, t_end: float) -> list[tuple[str, np.ndarray]]:
        """A note for each phase played before t_end (s) that is too short for the
        signals' smoothing width w (`Programme.short_phases`): it is smeared; and one
        when a programme played once ends before t_end: what the rest of the run does.
        One computation over the B designs' arrays, each note's numbers as ranges over
        the designs it applies to ("lasts 0.05 to 0.1 s")."""
        designs = (batch_size(params),)
        # one mask entry per design: the durations and w alone are (1,) when only other
        # parameters vary, and a sweep over k_E_hot counted "1 of 4 designs" (until
        # 2026-12-25)
        short = self.programme.short_phases(
            params.t_phase, params.w, params.phase_durations(), t_end, designs[0]
        )
        notes = []
        for k, name, d, peak, w, mask in short:
            # phase_k stop at phase_12: a later phase is lengthened in its file (the
            # note pointed phase 13 to phase_k too, until 2026-12-25)
            how = (
                "(phase_k, t_phase)"
                if k <= len(PHASE_NAMES)
                else f"(its duration in the programme, or t_phase: no phase_{k})"
            )
            what, remedy = f"phase {k} ({name!r})", f"lengthen it {how} or give a smaller w"
            note = short_phase_note(what, d[mask], peak[mask], w[mask], remedy)
            notes.append((note, mask))
        ended = self._programme_end_note(params, t_end, designs)
        return notes + ([ended] if ended else [])

    def _programme_end_note(self, params, t_end: float, designs: tuple):
        """(note, mask (B,)) when a programme played once ends before t_end (s) in some
        of the designs, else None: what the rest of the run does (no note said so until
        2026-12-25; the body then sits with every magnet and heater off)."""
        if self.programme.periodic:
            return None
        played = np.asarray(
            self.programme.played_durations(params.t_phase, params.phase_durations()),
            float,
        )
        ends = np.broadcast_to(played.reshape(played.shape[0], -1).sum(axis=0), designs)
        # not the run whose t_end is the programme's length (run_time), to rounding
        mask = ends * (1 + 1e-9) < t_end
        if not mask.any():
            return None
        springs = "cooling" if self.activation == "thermal" else "cold"
        return (
            f"the programme ends at {span(ends[mask], '.4g')} s, before t_end ="
            f" {t_end:g} s: it is played once (periodic = false), so from then on every"
            f" magnet and heater is off (no segment anchored, the SMA springs {springs});"
            " periodic = true repeats it instead",
            mask,
        )

    @classmethod
    def column_units(cls) -> dict[str, str]:
        units = {"x<i>": "m", "z<i>": "m", "theta<i>": "rad", "vx<i>": "m/s"}
        units.update({"vz<i>": "m/s", "omega<i>": "rad/s"})
        units.update({f"T_{k}<i>": "degC" for k in "ECL"})
        return units

    def run_time(self, params):
        """A programme played once has a natural run length: the sum of its played
        phases' durations, as t_phase and phase_1 ... phase_12 of `params` make them."""
        if self.programme.periodic:
            return None
        played = self.programme.played_durations(params.t_phase, params.phase_durations())
        return float(jnp.sum(played))

    def effective_values(self, params) -> dict[str, float]:
        """phase_k = 0 (the default) plays the programme's duration_k (s)."""
        given = params.phase_durations()
        return {
            f"phase_{k}": phase.duration
            for k, (phase, value) in enumerate(
                zip(self.programme.phases, given, strict=False), 1
            )
            if float(np.asarray(value)) == 0
        }

    @property
    def n_T(self) -> int:
        return 3 * (self.n_segments - 1) if self.activation == "thermal" else 0

    def columns(self) -> dict[str, list[str]]:
        n = self.n_segments
        r = range(1, n + 1)
        links = range(1, n)
        return {
            "q": [f"x{i}" for i in r] + [f"z{i}" for i in r] + [f"theta{i}" for i in r],
            "v": [f"vx{i}" for i in r] + [f"vz{i}" for i in r] + [f"omega{i}" for i in r],
            "T": [f"T_{k}{i}" for k in "ECL" for i in links] if self.n_T else [],
        }

    # -- signals and elements

    def drive(self, t, params):
        """The programme's signals at t (s): (magnets, heat_E, heat_C, heat_L), each
        channel axis first."""
        return self.programme.channels(
            t, params.t_phase, params.w, params.phase_durations()
        )

    def _elements(self, d, T, params, ref):
        mag, h_E, h_C, h_L = (like(c, ref) for c in d)
        if self.activation == "instant":
            a_E, a_C, a_L = h_E, h_C, h_L
            k_E = params.k_E_cold + a_E * (params.k_E_hot - params.k_E_cold)
            k_C = params.k_C_cold + a_C * (params.k_C_hot - params.k_C_cold)
            k_L = params.k_L_cold + a_L * (params.k_L_hot - params.k_L_cold)
        else:
            T_E, T_C, T_L = jnp.split(T, 3)
            a_E = thermal.activation(params, "E_", T_E)
            a_C = thermal.activation(params, "C_", T_C)
            a_L = thermal.activation(params, "L_", T_L)
            k_E = thermal.stiffness(params, "E_", a_E)
            k_C = thermal.stiffness(params, "C_", a_C)
            k_L = thermal.stiffness(params, "L_", a_L)
        return (mag, h_E, h_C, h_L), (a_E, a_C, a_L), (k_E, k_C, k_L)

    def _split(self, a):
        n = self.n_segments
        return a[:n], a[n : 2 * n], a[2 * n :]

    def _floor(self, q, params):
        """Corner offsets, elastic normal forces N_c and damping coefficients D_c."""
        _, z, th = self._split(q)
        rx, rz = corner_offsets(params, th)
        gap = (z + rz) / params.s_n
        N = params.k_n * params.s_n * softplus(-gap)
        D = params.c_n * sigmoid(-gap)
        return rx, rz, N, D

    # -- interface used by the integrator

    def rest_x(self, params, ref=None):
        """Rest x of the centres of mass, (n, ...) m: 0, -(length + gap), ..."""
        pitch = params.length + params.gap
        idx = jnp.arange(self.n_segments, dtype=jnp.result_type(pitch))
        idx = idx if ref is None else like(idx, ref)
        return -idx * pitch

    def initial_state(self, params, dtype=None, batch: tuple = ()) -> State:
        """At rest on the floor, each bottom corner carrying half of m g + F_mag s_i(0)."""
        dtype = check_dtype(dtype)
        n = self.n_segments
        zeros = jnp.zeros((n, *batch), dtype)
        mag = like(self.drive(jnp.asarray(0.0, dtype), params)[0], zeros)
        load = (params.m * G_GRAVITY + params.F_mag * mag) / 2
        gap = -params.s_n * _softplus_inv(load / (params.k_n * params.s_n))
        x = zeros + self.rest_x(params, zeros)
        z = zeros + params.height / 2 + gap
        q = jnp.concatenate([x, z, zeros]).astype(dtype)
        T = thermal.initial_temperature(params, self.n_T, batch, dtype)
        return State(q, jnp.zeros_like(q), T)

    def explicit_rates(self, d, state: State, params):
        """Non-stiff part: ((ax, az, alpha) (3n, ...), dT/dt (n_T, ...))."""
        x, z, th = self._split(state.q)
        vx, vz, om = self._split(state.v)
        signals, acts, ks = self._elements(d, state.T, params, x)
        mag, h_E, h_C, h_L = signals
        a_E, a_C, a_L = acts
        k_E, k_C, k_L = ks
        m, J = params.m, inertia(params)

        # floor elasticity (4 corners), gravity, magnets
        rx, rz, N, _ = self._floor(state.q, params)
        Fx = jnp.zeros_like(x)
        Fz = jnp.sum(N, axis=0) - m * G_GRAVITY - params.F_mag * mag
        tau = jnp.sum(rx * N, axis=0)

        # crawl links between low attachment points
        c, s = jnp.cos(th), jnp.sin(th)
        bz = -params.height / 2 + params.h_a
        bx = params.length / 2
        rPx, rPz = -c[:-1] * bx - s[:-1] * bz, -s[:-1] * bx + c[:-1] * bz
        rQx, rQz = c[1:] * bx - s[1:] * bz, s[1:] * bx + c[1:] * bz
        dx = x[:-1] + rPx - x[1:] - rQx
        dz = z[:-1] + rPz - z[1:] - rQz
        dist = jnp.sqrt(dx * dx + dz * dz + _EPS_D**2)
        ux, uz = dx / dist, dz / dist
        e = dist - params.gap
        de = ux * ((vx[:-1] - om[:-1] * rPz) - (vx[1:] - om[1:] * rQz)) + uz * (
            (vz[:-1] + om[:-1] * rPx) - (vz[1:] + om[1:] * rQx)
        )
        f = (
            -k_E * (e - a_E * params.delta_E)
            - k_C * (e - a_C * params.delta_C)
            - params.b * de
            + stop_force(e, de, params)  # the crawl's stroke stops, along the link
        )
        fx, fz = f * ux, f * uz
        none = jnp.zeros_like(f[:1])

        def on_front(a):  # per link -> per segment l (the link's front segment)
            return jnp.concatenate([a, none])

        def on_rear(a):  # per link -> per segment l+1
            return jnp.concatenate([none, a])

        Fx = Fx + on_front(fx) - on_rear(fx)
        Fz = Fz + on_front(fz) - on_rear(fz)
        tau = tau + on_front(rPx * fz - rPz * fx) - on_rear(rQx * fz - rQz * fx)

        # lift tendon: a couple pair of arm R_t; rolling damping on relative rotation
        e_L = params.R_t * (th[1:] - th[:-1])
        tension = k_L * params.s_t * softplus((e_L - a_L * params.delta_L) / params.s_t)
        couple = params.R_t * tension + params.b_r * (om[1:] - om[:-1])
        tau = tau + on_front(couple) - on_rear(couple)

        accel = jnp.concatenate([Fx / m, Fz / m, tau / J])
        if self.n_T:
            T_E, T_C, T_L = jnp.split(state.T, 3)
            T_rate = jnp.concatenate(
                [
                    thermal.temperature_rate(params, "E_", T_E, h_E),
                    thermal.temperature_rate(params, "C_", T_C, h_C),
                    thermal.temperature_rate(params, "L_", T_L, h_L),
                ]
            )
        else:
            T_rate = state.T
        return accel, T_rate

    def _implicit_forces(self, floor, vx, vz, om, params):
        """Friction and floor damping: generalised force (Fx, Fz, tau), each (n, ...)."""
        rx, rz, N, D = floor
        fric = -params.mu * N * jnp.tanh((vx - om * rz) / params.v_s)
        damp = -D * (vz + om * rx)
        return (
            jnp.sum(fric, axis=0),
            jnp.sum(damp, axis=0),
            jnp.sum(rx * damp - rz * fric, axis=0),
        )

    def implicit_accel(self, d, q, v, params):
        """Stiff part: friction and floor damping accelerations, (3n, ...)."""
        vx, vz, om = self._split(v)
        Fx, Fz, tau = self._implicit_forces(self._floor(q, params), vx, vz, om, params)
        return jnp.concatenate([Fx / params.m, Fz / params.m, tau / inertia(params)])

    def implicit_solve(self, d, q, v_hat, h, params):
        """v with v = v_hat + h * implicit_accel(d, q, v), per segment (3 unknowns):
        `floor_velocity`, on this state's floor, with derivatives of every order."""
        floor = self._floor(q, params)
        return floor_velocity(
            floor, v_hat, h, params.m, inertia(params), params.mu, params.v_s
        )

    def observe(self, t, state: State, params) -> dict:
        ref = state.q[: self.n_segments]
        signals, acts, _ = self._elements(self.drive(t, params), state.T, params, ref)
        mag, h_E, h_C, h_L = signals
        a_E, a_C, a_L = acts
        return {
            "magnets": mag,
            "heat_E": h_E,
            "heat_C": h_C,
            "heat_L": h_L,
            "a_E": a_E,
            "a_C": a_C,
            "a_L": a_L,
        }
