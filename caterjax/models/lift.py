"""The lift (rolling) model: the paper's eqs 7-8 with a smooth floor (docs/model.md 4).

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

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import InputError
from . import thermal
from .parameters import (
    G_GRAVITY,
    NITICU,
    NONNEG,
    POSITIVE,
    ThermalParams,
    coil_field,
    param,
    parameters,
    thermal_only,
)
from .phase_notes import short_phase_note, short_played
from .protocol import (
    GradCase,
    Line,
    MetricInfo,
    Model,
    Panel,
    batch_size,
    check_activation,
)
from .smoothing import sigmoid, softplus
from .state import State, check_dtype, like
from .trajectory import first_crossing, integral, peak_angle, time_to_angle

_M, _R = 0.2, 0.77  # kg, m (Table 2)

# The physical envelope of a lift run (Model.envelope).
# rad beyond the floor at 0 or pi: the smooth floor is soft, a default landing at
# 9.5 rad/s overshoots pi by 0.052 rad
ANGLE_TOLERANCE = 0.25
RATE_LIMIT = 100.0  # rad/s
# sqrt(k_f / I) h: the floor spring is explicit, its damping c_f implicit (damping
# ratio ~0.9 at the defaults); the default step gives 0.46 and is accurate to 6e-5 s.
FLOOR_STEP_LIMIT = 1.0
# the lift's one SMA element, for thermal.transition_metrics' names and notes
SPRING = (("L", "the lift spring"),)
# shared thermal constants the lift never reads (its moment is M_max a_L), and why
STIFFNESS_MODULI = ("G_M", "G_A")
WHY = (
    "the lift's moment is M_max times the spring's activation; G_M and G_A give a"
    " coil's stiffness, which the lift does not use"
)


@parameters
class LiftParams(ThermalParams):
    """Lift (rolling) parameters (SI units; temperatures in degC).

    I defaults to m R^2 (a point mass at R); `lift_params` keeps that relation when m or
    R is changed and I is not.
    """

    element_prefixes = ("L_",)

    m: float = param(_M, "kg", POSITIVE, "segment mass (Table 2)", per_segment=True)
    R: float = param(_R, "m", POSITIVE, "radius of curvature (Table 2)")
    b_r: float = param(0.033, "N m s/rad", NONNEG, "rolling damping (Table 2, b_rolling)")
    I: float = param(_M * _R**2, "kg m^2", POSITIVE, "moment of inertia, m R^2")  # noqa: E741
    M_max: float = param(1.9, "N m", NONNEG, "lift moment when fully hot; to identify")
    k_f: float = param(1e3, "N m/rad", NONNEG, "floor stiffness (smoothing)")
    phi_s: float = param(1e-3, "rad", POSITIVE, "floor smoothing angle")
    c_f: float = param(20.0, "N m s/rad", NONNEG, "floor damping (smoothing)")
    M_mag: float = param(
        0.0, "N m", NONNEG, "return magnet moment, on after the heater", scale=0.1
    )
    t_heat: float = param(10.0, "s", POSITIVE, "heater on from 0 to t_heat")
    w: float = param(0.02, "s", POSITIVE, "width of the smoothed on/off signals")
    L_d: float = coil_field(NITICU, "d", "lift spring (NiTiCu)")
    L_D_o: float = coil_field(NITICU, "D_o", "lift spring (NiTiCu)")
    L_n_c: float = coil_field(NITICU, "n_c", "lift spring (NiTiCu)")
    L_T_tr: float = coil_field(NITICU, "T_tr", "lift spring (NiTiCu)")


def lift_params(base: LiftParams | None = None, **values) -> LiftParams:
    """`base` (default LiftParams()) with `values` changed, keeping I = m R^2 when m or R
    changes and I is not given."""
    params = (base or LiftParams()).replace(**values)
    if "I" not in values and ("m" in values or "R" in values):
        # R * R, not R**2: a huge R gives inf (refused below), not OverflowError
        with np.errstate(over="ignore", under="ignore"):
            inertia = params.m * params.R * params.R
        _check_inertia(params, inertia)
        params = params.replace(I=inertia)
    return params


def _check_inertia(params, inertia) -> None:
    """InputError naming m and R when they are allowed but their I = m R^2 is not
    (an overflow or underflow); nothing for traced values (inside jit or vmap)."""
    leaves = (params.m, params.R, inertia)
    if any(isinstance(x, jax.core.Tracer) for x in leaves):
        return
    m, R, inertia = np.broadcast_arrays(*(np.asarray(x, dtype=float) for x in leaves))
    allowed = np.isfinite(m) & (m > 0) & np.isfinite(R) & (R > 0)
    bad = allowed & ~(np.isfinite(inertia) & (inertia > 0))
    if np.any(bad):
        i = np.flatnonzero(bad)[0]  # the first such design
        m, R, inertia = (float(a.reshape(-1)[i]) for a in (m, R, inertia))
        raise InputError(
            f"I = m R^2 = {inertia!r} kg m^2 (m = {m!r} kg, R = {R!r} m) is not allowed:"
            " it must be > 0 (finite); allowed: an m and R whose m R^2 is a finite"
            " positive number, or I given"
        )


def lift_metric(traj):
    """check-grad's metric: final angle (rad) + time to 60 deg (s) + 1e-3 * warming (K)."""
    t60, _ = first_crossing(traj.t, traj.q[:, 0], traj.v[:, 0], math.radians(60))
    warm = jnp.sum(traj.T[-1] - traj.T[0]) * 1e-3
    return traj.q[-1, 0] + t60 + warm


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
class LiftModel(Model):
    """Static configuration of a lift simulation: activation "instant" or "thermal"."""

    activation: str = "instant"

    def __post_init__(self):
        check_activation(self.activation)

    name = "lift"
    description = "one segment lifting about its pivot, past 90 deg and over (eqs 7-8)"
    default_dt = 5e-3  # s; time to 90 deg within 6e-5 s of Radau (docs/model.md)
    params_type = LiftParams
    n_segments = 1
    default_objective = "t_90"
    # "time to 90 deg: never reached": its note (t_90 = inf) would say it twice
    headline_flags = ("reached",)

    @classmethod
    def presets(cls):
        """paper: instant activation; prototype: thermal, Table 1 NiTiCu spring."""
        return {"paper": (LiftParams(), "instant"), "prototype": (LiftParams(), "thermal")}

    @classmethod
    def with_values(cls, params, values: dict):
        return lift_params(params, **values)

    @classmethod
    def inert_parameters(cls, activation: str) -> set[str]:
        # the lift moment is M_max a_L: the shear moduli, which give a coil's stiffness
        # (thermal.coil), play no part in either activation (until 2026-12-25 a thermal
        # run took --set G_M=1e9 and ran unchanged)
        if activation == "instant":
            return thermal_only(cls.params_type.names(), LiftParams.element_prefixes)
        return set(STIFFNESS_MODULI)

    def unused_parameters(self) -> dict[str, str]:
        return {**super().unused_parameters(), **dict.fromkeys(STIFFNESS_MODULI, WHY)}

    @classmethod
    def column_units(cls) -> dict[str, str]:
        return {"phi": "rad", "omega": "rad/s", "T_L": "degC"}

    @property
    def n_T(self) -> int:
        return 1 if self.activation == "thermal" else 0

    def columns(self) -> dict[str, list[str]]:
        return {"q": ["phi"], "v": ["omega"], "T": ["T_L"] if self.n_T else []}

    def initial_state(self, params, dtype=None, batch: tuple = ()) -> State:
        dtype = check_dtype(dtype)
        zero = jnp.zeros((1, *batch), dtype)
        return State(
            zero, zero, thermal.initial_temperature(params, self.n_T, batch, dtype)
        )

    def drive(self, t, params):
        """(heater signal, magnet signal) at t (s)."""
        return heater_signal(t, params), magnet_signal(t, params)

    def batch_notes(self, params, t_end: float) -> list[tuple[str, np.ndarray]]:
        """A note for the designs whose heating (0 to t_heat) is too short for the
        signals' smoothing width w (`phase_notes`): the heater never reaches full
        (until 2026-12-25 nothing said so; at t_heat = 0.05 s it peaks at 55 %)."""
        # one phase, played once from t = 0
        heating = np.reshape(np.asarray(params.t_heat, float), (1, -1))
        short = short_played(heating, [0], params.w, t_end, batch_size(params))
        remedy = "lengthen it (t_heat) or give a smaller w"
        what = "the heating (from 0 to t_heat)"
        return [
            (short_phase_note(what, d[mask], peak[mask], w[mask], remedy), mask)
            for _, d, peak, w, mask in short
        ]

    def _activation(self, d, T, params, ref):
        """(heater signal, activation), each (1, ...) like the state ref."""
        heat = like(d[0][None], ref)
        if self.activation == "instant":
            return heat, heat
        return heat, thermal.activation(params, "L_", T)

    def explicit_rates(self, d, state: State, params):
        """(angular acceleration (1,) in rad/s^2 without damping, dT/dt (n_T,))."""
        phi = state.q
        heat, a_L = self._activation(d, state.T, params, phi)
        floor = (
            params.k_f
            * params.phi_s
            * (softplus(-phi / params.phi_s) - softplus((phi - math.pi) / params.phi_s))
        )
        moment = (
            params.M_max * a_L
            - params.m * G_GRAVITY * params.R * jnp.cos(phi)
            + floor
            - params.M_mag * like(d[1][None], phi)
        )
        if self.n_T:
            T_rate = thermal.temperature_rate(params, "L_", state.T, heat)
        else:
            T_rate = state.T
        return moment / params.I, T_rate

    def _damping(self, q, params):
        return (params.b_r + params.c_f * _contact(q, params)) / params.I

    def implicit_accel(self, d, q, v, params):
        """Damping: -(b_r + c_f * contact) w / I, rad/s^2."""
        return -self._damping(q, params) * v

    def implicit_solve(self, d, q, v_hat, h, params):
        """w with w = w_hat + h * implicit_accel (linear, closed form)."""
        return v_hat / (1 + h * self._damping(q, params))

    has_implicit_flow = True

    def implicit_flow(self, d, q, v, a, h, params):
        """w(h) of w' = a - c w, c = (b_r + c_f contact) / I frozen: exact,
        w0 e^{-c h} + a h (1 - e^{-c h}) / (c h)."""
        z = -h * self._damping(q, params)
        small = z > -1e-8  # (e^z - 1) / z = 1 + z/2 + ...; both forms agree there
        phi = jnp.where(small, 1 + 0.5 * z, jnp.expm1(z) / jnp.where(small, -1.0, z))
        return v * jnp.exp(z) + a * h * phi

    def observe(self, t, state: State, params) -> dict:
        d = self.drive(t, params)
        heat, a_L = self._activation(d, state.T, params, state.q)
        return {
            "heater": heat,
            "magnet": like(d[1][None], state.q),
            "a_L": a_L,
        }

    # -- outputs ------------------------------------------------------------------------
    def metric_info(self) -> dict[str, MetricInfo]:
        info = {
            "t_90": MetricInfo("s", "time to 90°"),
            "peak_angle": MetricInfo("rad", "peak angle", True),
        }
        if self.n_T:
            info["heat_input"] = MetricInfo("J", "heat input")
            info.update(thermal.transition_info(SPRING))
        return info

    def sweep_overview(self) -> tuple[str, ...]:
        return ("t_90", "peak_angle", "heat_input")

    def flag_notes(self, values: dict | None = None) -> dict[str, str]:
        notes = {"reached": "90 deg not reached (t_90 = inf)"}
        if self.n_T:
            moment = "its lift moment (M_max a_L)"
            longer = "a longer t_heat"
            notes.update(thermal.transition_notes(SPRING, longer, values, moment))
        return notes

    def metrics(self, params, traj):
        """t_90 (s, +inf if never reached), peak_angle (rad); thermal: heat_input (J)
        and peak_activation_L (-), the spring's largest activation, flagged
        (`transition_L`) when it was heated but never reached its transition."""
        t90, reached = time_to_angle(traj)
        values = {"t_90": t90, "peak_angle": peak_angle(traj)}
        flags = {"reached": reached}
        if self.n_T:
            power = thermal.coil(params, "L_").P_el
            values["heat_input"] = power * integral(traj.signals["heater"][:, 0], traj.t)
            peaks, reached = thermal.transition_metrics(traj.signals, SPRING, "heater")
            values.update(peaks)
            flags.update(reached)
        finite = [v for k, v in values.items() if k != "t_90"]
        ok = ~jnp.isnan(t90) & jnp.all(jnp.isfinite(jnp.array(finite)))
        return values, {"ok": ok, **flags}

    def envelope(self, params, traj) -> dict:
        phi, omega = traj.q[:, 0], traj.v[:, 0]
        floor_rate = jnp.sqrt(params.k_f / params.I)
        checks = {
            "angle": jnp.all(
                (phi >= -ANGLE_TOLERANCE) & (phi <= math.pi + ANGLE_TOLERANCE)
            ),
            "rate": jnp.all(jnp.abs(omega) <= RATE_LIMIT),
            "step": floor_rate * traj.h <= FLOOR_STEP_LIMIT,
        }
        if self.n_T:
            checks["temperature"] = thermal.temperatures_physical(params, traj.T)
        return checks

    def check_notes(self) -> dict[str, str]:
        return {
            "angle": f"phi left [0, pi] by more than {ANGLE_TOLERANCE} rad",
            "rate": f"|omega| exceeded {RATE_LIMIT:.0f} rad/s",
            "step": "step too large for the floor (sqrt(k_f / I) dt >"
            f" {FLOOR_STEP_LIMIT}); use a smaller dt",
            "temperature": thermal.temperature_note("the lift spring"),
        }

    def summary(self, params, traj) -> dict:
        """t_90 (s; null when never reached) and peak_angle (rad); both null when the
        run is not ok (its numbers would mislead)."""
        if not bool(traj.ok):
            return {"t_90": None, "peak_angle": None}
        t90, _ = time_to_angle(traj)
        return {"t_90": float(t90), "peak_angle": float(peak_angle(traj))}

    def headline(self, summary: dict) -> str:
        t90 = summary["t_90"]
        if summary["peak_angle"] is None:  # both null: the run is not ok
            shown = "not reported (the run is not ok)"
        elif t90 is None or not math.isfinite(t90):
            # said once, here, with how far it got (its flag's note is not repeated)
            shown = (
                f"never reached (peak angle {math.degrees(summary['peak_angle']):.1f} deg)"
            )
        else:
            shown = f"{t90:.4f} s"
        return f"lift, {self.activation}: time to 90 deg: {shown}"

    def panels(self, params, traj) -> list[Panel]:
        """The paper's Figure 10: angle with 90 deg and t_90 marked (not when the run
        is not ok: summary.json reports no t_90 then); signals; T_L."""
        t90, found = (float(x) for x in time_to_angle(traj, math.pi / 2))
        if not bool(traj.ok):
            found, why = False, " (run not ok: t_90 not reported)"
        else:
            why = "" if found else " (90° not reached)"
        title = "Lift: angle of the segment" + why
        panels = [
            Panel(
                title,
                "angle φ (deg)",
                (Line("angle φ", np.degrees(np.asarray(traj.q[:, 0]))),),
                hlines=((90.0, "90°"),),
                points=((t90, 90.0, f"t_90 = {t90:.3f} s"),) if found else (),
                yticks=tuple(range(0, 181, 30)),
            ),
            Panel(
                "Heater, return magnet and activation",
                "signal (0–1)",
                (
                    Line("heater h_L", np.asarray(traj.signals["heater"])[:, 0]),
                    Line("return magnet s_L", np.asarray(traj.signals["magnet"])[:, 0]),
                    Line("activation a_L", np.asarray(traj.signals["a_L"])[:, 0], "--"),
                ),
            ),
        ]
        if self.n_T:
            temps = (Line("T_L", np.asarray(traj.T)[:, 0]),)
            levels = thermal.transition_levels(params, SPRING)
            panels.append(
                Panel("Lift spring temperature", "temperature (°C)", temps, hlines=levels)
            )
        return panels

    @classmethod
    def gradcheck_cases(cls) -> list[GradCase]:
        return [
            GradCase(
                "lift instant", cls(), LiftParams(M_mag=0.1, t_heat=1.0), 1.5, lift_metric
            ),
            GradCase("lift thermal", cls("thermal"), LiftParams(), 5.0, lift_metric),
        ]
