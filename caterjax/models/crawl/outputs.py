"""What a crawl run reports: metrics, summary, figure panels, check-grad cases.

Metrics (one sweep column each; integrals by the trapezoidal rule on the saved samples):

    displacement_i (m)       final minus initial position of segment i
    mean_speed_i (m/s)       displacement_i / t_end
    slip_i (m)               slip of segment i while anchored: integral of s_i |v_i| dt
    mean_speed (m/s)         centre-of-mass speed, sum m_i displacement_i / (M t_end)
    heat_input (J)           thermal only: integral of P_el h(t) dt over all elements
    cost_of_transport (-)    thermal only: heat_input / (M g centre-of-mass travel),
                             NaN (and flagged) when that travel is <= 0
    peak_activation_E, _C (-)  thermal only: the largest activation reached by the
                             least activated expander, contractor (`thermal.
                             peak_activation`); below 0.5 one was heated but never
                             reached its transition temperature (flagged
                             `transition_E`, `transition_C`)

A run is not ok (`envelope`) when it diverged, when a link went further than
STOP_TOLERANCE beyond a stroke stop, when a temperature left its range
(`thermal.temperatures_physical`), or when the step was too large for the stiffest
explicit term. The springs are explicit,
and the explicit half of ARS(2,2,2) has the stability function 1 + z + z^2/2, so an
undamped oscillation at omega grows by |R(i omega h)| = sqrt(1 + (omega h)^4 / 4) per
step: by exp(N (omega h)^4 / 8) over N steps. The check asks N (omega h)^4 / 8 <=
STEP_GROWTH, with omega^2 = c max_t,l (k_E + k_C + engaged stop stiffness) / min m,
c = 2 (1 + cos(pi / n)) (`chain_factor`: 2 for two segments, 3 for three, towards
4). Measured on the default 6 s crawl with a stiff expander (k_E_hot 1e2..1e4 N/m)
against a 16x finer step: exponents up to 2.4 agree to mm (stick-slip limits them
there); 7.5 and above are wrong by decimetres to 1e10 m. Friction damps such modes,
so the check is conservative. A run whose error was estimated (Trajectory.err_est)
passes it also when err_est <= STEP_EVIDENCE: the run at twice the step that the
estimate compares it with grows the same undamped mode by e^(8 G) over its N / 2 steps
where this run grows it by e^G (G = N (omega h)^4 / 8), so with G > STEP_GROWTH a mode
that grew in this run differs between the two by at least e^(7 G) - 1 > 1e9 times what
it grew to here; an estimate within STEP_EVIDENCE shows that friction damped it (the
prototype preset with five or more segments: G = 3.13-3.54 at the default step,
err_est 5.9e-11 m, positions 1.0e-11 m from a run at a sixteenth of the step;
stiff expanders that the check catches, k_E_hot 6.4e3-3e4 N/m, have err_est 1.7-4.6 m;
measured 2026-12-25).

The SMA elements do work when their stiffness switches, so some stiff, long-stroke
gaits pump energy into the link's oscillation (parametric resonance): a property of
the equations, which the stops bound and design constraints (anchored slip) exclude.
"""

from __future__ import annotations

import math

import jax.numpy as jnp
import numpy as np

from .. import thermal
from ..parameters import G_GRAVITY
from ..protocol import GradCase, Line, MetricInfo, Panel, fixed, temperature_panel
from ..trajectory import displacement, integral, mean_speed
from .stops import stop_contact

# the SMA elements of a link: parameter prefix (without "_") and one of them, named
ELEMENTS = (("E", "an expander"), ("C", "a contractor"))
STOP_TOLERANCE = 0.02  # m: a link further than this beyond a stop is not physical
# Largest growth exponent N (omega h)^4 / 8 an undamped mode of the stiffest explicit
# spring may have over the run's N steps (see the module doc).
STEP_GROWTH = 3.0
# m: an error estimate within this passes the step check whatever the growth exponent
# (the module doc)
STEP_EVIDENCE = 1e-3


def chain_factor(n: int) -> float:
    """c with omega_max^2 <= c k_max / m_min for a chain of n segments: the largest
    eigenvalue of the path's Laplacian, 2 (1 + cos(pi / n)). The stiffness matrix is
    at most k_max times that Laplacian and the mass matrix at least m_min I, so the
    chain's fastest mode is bounded by it; with equal springs and masses it is that
    mode. (Until 2026-12-24 the check took 4, the bound of an endless chain, for every
    n > 2, which flagged runs of 3 segments at 16/9 times their growth.)"""
    return 2.0 * (1.0 + math.cos(math.pi / n))


def crawl_metric(traj):
    """check-grad's metric: sum x_i (m) + 1 s * sum v_i + 1e-3 m/K * sum (T - T(0))."""
    warm = jnp.sum(traj.T[-1] - traj.T[0]) * 1e-3
    return jnp.sum(traj.q[-1]) + jnp.sum(traj.v[-1]) + warm


class CrawlOutputs:
    """The output half of the crawl model (mixed into CrawlModel)."""

    def metric_info(self) -> dict[str, MetricInfo]:
        info = {}
        for family, unit, text, best in (
            ("displacement", "m", "displacement of segment {i}", True),
            ("mean_speed", "m/s", "mean speed of segment {i}", True),
            ("slip", "m", "slip of segment {i} while anchored", False),
        ):
            for i in range(1, self.n_segments + 1):
                info[f"{family}_{i}"] = MetricInfo(unit, text.format(i=i), best)
        info["mean_speed"] = MetricInfo("m/s", "mean speed, centre of mass", True)
        if self.activation == "thermal":
            info["heat_input"] = MetricInfo("J", "heat input")
            info["cost_of_transport"] = MetricInfo("", "cost of transport")
            info.update(thermal.transition_info(ELEMENTS))
        return info

    def sweep_overview(self) -> tuple[str, ...]:
        return ("mean_speed", "mean_speed_1", "slip", "heat_input", "cost_of_transport")

    def flag_notes(self, values: dict | None = None) -> dict[str, str]:
        notes = {"moved": "no forward travel (cost_of_transport undefined)"}
        if self.activation == "thermal":
            notes.update(thermal.transition_notes(ELEMENTS, "a longer t_phase", values))
        return notes

    def metrics(self, params, traj):
        n = self.n_segments
        disp = displacement(traj)
        duration = traj.t[-1] - traj.t[0]
        slip = integral(traj.signals["magnets"] * jnp.abs(traj.v), traj.t)
        mass = jnp.broadcast_to(jnp.asarray(params.m), (n,))
        travel = jnp.sum(mass * disp) / jnp.sum(mass)  # centre of mass, m
        values = {}
        for family, per in (("displacement", disp), ("mean_speed", disp / duration)):
            values.update({f"{family}_{i + 1}": per[i] for i in range(n)})
        values.update({f"slip_{i + 1}": slip[i] for i in range(n)})
        values["mean_speed"] = travel / duration
        flags = {}
        if self.activation == "thermal":
            heat = thermal.coil(params, "E_").P_el * jnp.sum(
                integral(traj.signals["heat_E"], traj.t)
            ) + thermal.coil(params, "C_").P_el * jnp.sum(
                integral(traj.signals["heat_C"], traj.t)
            )
            moved = travel > 0
            weight = jnp.sum(mass) * G_GRAVITY * jnp.where(moved, travel, 1.0)
            values["heat_input"] = heat
            values["cost_of_transport"] = jnp.where(moved, heat / weight, jnp.nan)
            flags["moved"] = moved
            peaks, reached = thermal.transition_metrics(traj.signals, ELEMENTS)
            values.update(peaks)
            flags.update(reached)
        finite = [v for k, v in values.items() if k != "cost_of_transport"]
        flags["ok"] = jnp.all(jnp.isfinite(jnp.array(finite)))
        return values, flags

    def envelope(self, params, traj) -> dict:
        n = self.n_segments
        e = traj.q[:, :-1] - traj.q[:, 1:]
        tol = STOP_TOLERANCE
        within = jnp.all((e >= params.e_min - tol) & (e <= params.e_max + tol))
        k_E, k_C = self.stiffness(params, traj.signals["a_E"], traj.signals["a_C"])
        low, high = stop_contact(e, params)
        k = k_E + k_C + params.k_s * (low + high)
        m_min = jnp.min(jnp.broadcast_to(jnp.asarray(params.m), (n,)))
        omega = jnp.sqrt(chain_factor(n) * jnp.max(k) / m_min)
        growth = traj.t[-1] / traj.h * (omega * traj.h) ** 4 / 8
        # a NaN err_est (not estimated) compares false: the growth bound alone
        step = (growth <= STEP_GROWTH) | (traj.err_est <= STEP_EVIDENCE)
        checks = {"stops": within, "step": step}
        if self.n_T:
            checks["temperature"] = thermal.temperatures_physical(params, traj.T)
        return checks

    def check_notes(self) -> dict[str, str]:
        return {
            "stops": f"a link went more than {STOP_TOLERANCE} m beyond a stroke stop",
            "step": "step too large for the stiffest spring (an undamped mode could"
            f" grow by more than e^{STEP_GROWTH:.0f}); use a smaller dt",
            "temperature": thermal.temperature_note("an element"),
        }

    def summary(self, params, traj) -> dict:
        return {"displacement": displacement(traj), "mean_speed": mean_speed(traj)}

    def headline(self, summary: dict) -> str:
        # a diverged run's 1e300 m in 4 significant digits, not 300 digits and 4 decimals
        disp = ", ".join(
            fixed(x) if abs(x) < 1e6 else f"{x:.4g}"
            for x in np.asarray(summary["displacement"]).tolist()
        )
        return f"crawl, {self.activation}: displacement per segment (m): {disp}"

    def panels(self, params, traj) -> list[Panel]:
        """The paper's Figure 9: signals, positions, velocities, accelerations (and
        temperatures in thermal mode)."""
        n = self.n_segments
        sig = {k: np.asarray(v) for k, v in traj.signals.items()}
        lanes = [Line(f"magnet {i + 1}", sig["magnets"][:, i]) for i in range(n)]
        for link in range(n - 1):
            lanes.append(Line(f"heater E{link + 1}", sig["heat_E"][:, link]))
            lanes.append(Line(f"heater C{link + 1}", sig["heat_C"][:, link]))
        accel = np.asarray(self.accelerations(params, traj))
        panels = [
            Panel(
                "A. Magnet and heater signals (each lane 0 to 1)",
                "on / off",
                tuple(lanes),
                lanes=True,
            ),
        ]
        for values, label, title in (
            (np.asarray(traj.q), "position x (m)", "B. Position of the segments"),
            (np.asarray(traj.v), "velocity v (m/s)", "C. Velocity of the segments"),
            (accel, "acceleration (m/s²)", "D. Acceleration of the segments"),
        ):
            lines = tuple(Line(f"segment {i + 1}", values[:, i]) for i in range(n))
            panels.append(Panel(title, label, lines))
        if self.n_T:
            levels = thermal.transition_levels(params, ELEMENTS)
            title = "E. SMA element temperatures"
            panels.append(temperature_panel(self, traj, title, levels))
        return panels

    @classmethod
    def gradcheck_cases(cls) -> list[GradCase]:
        params = cls.params_type
        return [
            GradCase("crawl instant", cls(), params(delta_C=-0.02), 1.5, crawl_metric),
            # a stronger supply so the thermal springs move within a short run
            GradCase(
                "crawl thermal",
                cls(activation="thermal"),
                params(V=30.0, delta_E=0.01, delta_C=-0.01),
                1.5,
                crawl_metric,
            ),
        ]
