"""What a crawl run reports: metrics, summary, figure panels, check-grad cases.

Metrics (one sweep column each; integrals by the trapezoidal rule on the saved samples):

    displacement_i (m)       final minus initial position of segment i
    mean_speed_i (m/s)       displacement_i / t_end
    slip_i (m)               slip of segment i while anchored: integral of s_i |v_i| dt
    mean_speed (m/s)         centre-of-mass speed, sum m_i displacement_i / (M t_end)
    heat_input (J)           thermal only: integral of P_el h(t) dt over all elements
    cost_of_transport (-)    thermal only: heat_input / (M g centre-of-mass travel),
                             NaN (and flagged) when that travel is <= 0

A run is not ok when it diverged (`trajectory.bounded`) or ran away: a link stretched or
compressed by more than RUNAWAY_FACTOR times the larger stroke (at least RUNAWAY_FLOOR).
The SMA elements do work when their stiffness switches, so some stiff, long-stroke
gaits pump energy into the link's oscillation (parametric resonance): a property of the
equations, not of the numerics, and no robot.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np

from .. import thermal
from ..parameters import G_GRAVITY
from ..protocol import GradCase, Line, MetricInfo, Panel
from ..trajectory import bounded, displacement, integral, mean_speed

RUNAWAY_FACTOR, RUNAWAY_FLOOR = 10.0, 0.01  # -, m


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
        return info

    def sweep_overview(self) -> tuple[str, ...]:
        return ("mean_speed", "mean_speed_1", "slip", "heat_input", "cost_of_transport")

    def flag_notes(self) -> dict[str, str]:
        return {
            "ok": "runaway (a link beyond 10x the stroke)",
            "moved": "no forward travel (cost_of_transport undefined)",
        }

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
        finite = [v for k, v in values.items() if k != "cost_of_transport"]
        flags["finite"] = bounded(traj) & jnp.all(jnp.isfinite(jnp.array(finite)))
        stroke = jnp.maximum(jnp.maximum(params.delta_E, -params.delta_C), RUNAWAY_FLOOR)
        extension = jnp.abs(traj.q[:, :-1] - traj.q[:, 1:])
        flags["ok"] = flags["finite"] & jnp.all(extension <= RUNAWAY_FACTOR * stroke)
        return values, flags

    def summary(self, params, traj) -> dict:
        return {"displacement": displacement(traj), "mean_speed": mean_speed(traj)}

    def headline(self, summary: dict) -> str:
        disp = ", ".join(f"{x:.4f}" for x in np.asarray(summary["displacement"]).tolist())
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
            temps = np.asarray(traj.T)
            lines = tuple(
                Line(name, temps[:, i]) for i, name in enumerate(self.columns()["T"])
            )
            panels.append(Panel("E. SMA element temperatures", "temperature (°C)", lines))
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
