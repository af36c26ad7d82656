"""What a planar run reports: metrics, summary, figure panels, animation, check-grad.

Metrics (one sweep column each; integrals by the trapezoidal rule on the saved samples):

    displacement (m)         centre of mass: sum m_i (x_i(end) - x_i(0)) / sum m_i
    mean_speed (m/s)         displacement / run time
    displacement_i (m)       segment i's centre of mass, x_i(end) - x_i(0)
    peak_angle_i (rad)       largest |theta_i|
    t_90_i (s)               first time |theta_i| reaches 90 deg (cubic Hermite between
                             samples), +inf if never
    t_roll (s)               the first of the t_90_i: when a segment passed 90 deg
    contact_losses (-)       corner lift-offs: times a corner's gap above the floor rises
                             through CONTACT_GAP (1 mm), all corners of all segments,
                             at every step (`PlanarOutputs.contacts`)
    airborne (-)             times a whole segment left the floor (its lowest corner
                             rising through CONTACT_GAP, at every step): a hop, not a
                             roll
    energy_E<l>, energy_C<l>, energy_L<l> (J)   thermal only: Joule energy of each
                             heater, P_el * integral of its signal dt
    energy (J)               thermal only: their sum
    cost_of_transport (-)    thermal only: energy / (M g displacement); NaN (flagged
                             `moved`) when the centre of mass did not move forward
    peak_activation_E, _C, _L (-)  thermal only: the largest activation reached by the
                             least activated heated expander, contractor, lift tendon
                             (`thermal.peak_activation`); below 0.5 one was heated but
                             never reached its transition temperature (flagged
                             `transition_E`, `_C`, `_L`)

Envelope checks (Trajectory.checks, so `ok` for simulate, sweeps and fits): grounded
(nothing airborne), floor (no corner more than PENETRATION_LIMIT into the floor), both
at every step, and,
thermal, temperature (no coil above thermal.TEMPERATURE_LIMIT or below ambient).
Metric flags: ok (the metrics are finite), moved (thermal), reached (programmes that heat a
lift tendon: some segment passed 90 deg), transition_E, _C, _L (thermal: every heated
element of the kind reached its transition temperature). The summary of a run that is
not ok nulls what is read from its states (`PlanarOutputs.summary`).
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np

from .. import thermal
from ..parameters import G_GRAVITY
from ..protocol import (
    GradCase,
    Line,
    MetricInfo,
    Panel,
    Scene,
    Spring,
    fixed,
    temperature_panel,
)
from ..trajectory import first_crossing, integral

# the SMA elements of a link: parameter prefix (without "_") and one of them, named
ELEMENTS = (("E", "an expander"), ("C", "a contractor"), ("L", "a lift tendon"))
CONTACT_GAP = 1e-3  # m: a corner (or segment) this high above the floor is off it

# The summary lists each played phase and the figure shades it, at most this many: a
# periodic programme with a tiny t_phase (1e-300 is allowed) plays astronomically
# many within t_end, and listing them all ran out of memory (found 2026-12-18 by
# tests/test_cli_errors.py).
MAX_SPANS = 1000
PENETRATION_LIMIT = 5e-3  # m: deeper into the floor is not physical (5x a magnet's 1 mm)
# Corner signs in the body frame: front-bottom, rear-bottom, front-top, rear-top.
CORNER_X = (1.0, -1.0, 1.0, -1.0)
CORNER_Z = (-1.0, -1.0, 1.0, 1.0)


def planar_metric(traj):
    """check-grad's metric: sum q (m, rad) + 0.1 s * sum v + 1e-3 m/K * warming."""
    warm = jnp.sum(traj.T[-1] - traj.T[0]) * 1e-3
    return jnp.sum(traj.q[-1]) + 0.1 * jnp.sum(traj.v[-1]) + warm


def corner_offsets(params, th):
    """World offsets (r_x, r_z) of the four corners from their segment's centre of mass,
    each (4, *th.shape) m, for tilts th (rad)."""
    shape = (4,) + (1,) * jnp.ndim(th)
    dtype = jnp.result_type(th)  # the run's float (a float32 run with x64 enabled too)
    bx = jnp.reshape(jnp.asarray(CORNER_X, dtype), shape) * (params.length / 2)
    bz = jnp.reshape(jnp.asarray(CORNER_Z, dtype), shape) * (params.height / 2)
    c, s = jnp.cos(th), jnp.sin(th)
    return c * bx - s * bz, s * bx + c * bz


def corner_gaps(params, z, th):
    """Heights of the four corners above the floor, (4, *z.shape) m, for centre-of-mass
    heights z (m) and tilts th (rad)."""
    return z + corner_offsets(params, th)[1]


def time_to_tilt(traj, n, i, angle=math.pi / 2):
    """(time in s, found) at which |theta_i| (0-based i) first reaches `angle` (rad)."""
    th, om = traj.q[:, 2 * n + i], traj.v[:, 2 * n + i]
    return first_crossing(traj.t, jnp.abs(th), jnp.sign(th) * om, angle)


def rising(before, after):
    """1 where a gap rose through CONTACT_GAP from `before` to `after` (m), else 0."""
    return ((before < CONTACT_GAP) & (after >= CONTACT_GAP)).astype(after.dtype)


def contact_fold(params, acc, q):
    """The contact record (`PlanarOutputs.monitor_start`) after one more state of
    coordinates q (3n, *batch), from acc (None: q is the first state)."""
    n = q.shape[0] // 3
    gaps = corner_gaps(params, q[n : 2 * n], q[2 * n :])  # (4, n, *batch)
    deepest = jnp.min(gaps, axis=(0, 1))
    if acc is None:
        zero = jnp.zeros_like(gaps)
        return {"gaps": gaps, "lift_offs": zero, "hops": zero[0], "deepest": deepest}
    return {
        "gaps": gaps,
        "lift_offs": acc["lift_offs"] + rising(acc["gaps"], gaps),
        "hops": acc["hops"] + rising(jnp.min(acc["gaps"], axis=0), jnp.min(gaps, axis=0)),
        "deepest": jnp.minimum(acc["deepest"], deepest),
    }


class PlanarOutputs:
    """The output half of the planar model (mixed into PlanarModel)."""

    def _split_q(self, traj):
        n = self.n_segments
        return traj.q[:, :n], traj.q[:, n : 2 * n], traj.q[:, 2 * n :]

    @property
    def lifts_something(self) -> bool:
        return any(any(p.lifts) for p in self.programme.phases)

    def metric_info(self) -> dict[str, MetricInfo]:
        n = self.n_segments
        info = {
            "displacement": MetricInfo("m", "displacement, centre of mass", True),
            "mean_speed": MetricInfo("m/s", "mean speed, centre of mass", True),
            "t_roll": MetricInfo("s", "first time a segment passes 90°"),
        }
        for i in range(1, n + 1):
            info[f"displacement_{i}"] = MetricInfo(
                "m", f"displacement of segment {i}", True
            )
        for i in range(1, n + 1):
            info[f"peak_angle_{i}"] = MetricInfo(
                "rad", f"peak |angle| of segment {i}", True
            )
        for i in range(1, n + 1):
            info[f"t_90_{i}"] = MetricInfo("s", f"time segment {i} passes 90°")
        info["contact_losses"] = MetricInfo("", "corner lift-offs")
        info["airborne"] = MetricInfo("", "segments leaving the floor")
        if self.n_T:
            for k, what in (("E", "expander"), ("C", "contractor"), ("L", "lift tendon")):
                for link in range(1, n):
                    info[f"energy_{k}{link}"] = MetricInfo(
                        "J", f"Joule energy, {what} {link}"
                    )
            info["energy"] = MetricInfo("J", "Joule energy, all heaters")
            info["cost_of_transport"] = MetricInfo("", "cost of transport")
            info.update(thermal.transition_info(ELEMENTS))
        return info

    def sweep_overview(self) -> tuple[str, ...]:
        return ("displacement", "t_roll", "peak_angle", "energy", "cost_of_transport")

    def monitor_start(self, params, state):
        """The contact record, folded over every step of a run (an impact is over
        within about 10 ms, between the saved samples: on 200 random instant designs
        of the roll programme at 1 ms steps, 2 went more than PENETRATION_LIMIT into
        the floor between samples 5 ms apart, 4 between samples 20 ms apart; measured
        2026-12-25): the corners' gaps above the floor (4, n, *batch) m at the last
        state, the lift-offs of each corner and the hops of each segment so far (its
        lowest corner rising through CONTACT_GAP), and the deepest gap (*batch) m."""
        return contact_fold(params, None, state.q)

    def monitor_step(self, params, acc, state):
        return contact_fold(params, acc, state.q)

    def contacts(self, params, traj) -> dict:
        """The contact record of a run (`monitor_start`): over every step of the run
        (Trajectory.monitored), or over the saved samples of a trajectory that was not
        made by the integrator."""
        if traj.monitored is not None:
            return traj.monitored

        def fold(acc, q):
            return contact_fold(params, acc, q), None

        return jax.lax.scan(fold, contact_fold(params, None, traj.q[0]), traj.q[1:])[0]

    def envelope(self, params, traj) -> dict:
        """Physical: no segment airborne, no corner more than PENETRATION_LIMIT into
        the floor (both at every step: `contacts`), in thermal mode every coil between
        ambient (less thermal.BELOW_AMBIENT) and thermal.TEMPERATURE_LIMIT (the run's
        samples)."""
        record = self.contacts(params, traj)
        checks = {
            "grounded": jnp.sum(record["hops"]) == 0,
            "floor": record["deepest"] > -PENETRATION_LIMIT,
        }
        if self.n_T:
            checks["temperature"] = thermal.temperatures_physical(params, traj.T)
        return checks

    def check_notes(self) -> dict[str, str]:
        return {
            "grounded": "a segment left the floor entirely (airborne)",
            "floor": f"a corner went more than {PENETRATION_LIMIT * 1e3:.0f} mm into the"
            " floor",
            "temperature": thermal.temperature_note("a coil"),
        }

    def flag_notes(self, values: dict | None = None) -> dict[str, str]:
        notes = {"moved": "no forward travel (cost_of_transport undefined)"}
        if self.lifts_something:
            notes["reached"] = "no segment passed 90 deg (t_roll = inf)"
        if self.n_T:
            longer = "a longer t_phase or phase_k"
            notes.update(thermal.transition_notes(ELEMENTS, longer, values))
        return notes

    def metrics(self, params, traj):
        n = self.n_segments
        x, _, th = self._split_q(traj)
        duration = traj.t[-1] - traj.t[0]
        mass = jnp.broadcast_to(jnp.asarray(params.m), (n,))
        disp = x[-1] - x[0]
        travel = jnp.sum(mass * disp) / jnp.sum(mass)
        values = {"displacement": travel, "mean_speed": travel / duration}
        t90 = [time_to_tilt(traj, n, i) for i in range(n)]
        values["t_roll"] = jnp.min(jnp.array([t for t, _ in t90]))
        values.update({f"displacement_{i + 1}": disp[i] for i in range(n)})
        peak = jnp.max(jnp.abs(th), axis=0)
        values.update({f"peak_angle_{i + 1}": peak[i] for i in range(n)})
        values.update({f"t_90_{i + 1}": t90[i][0] for i in range(n)})
        record = self.contacts(params, traj)
        values["contact_losses"] = jnp.sum(record["lift_offs"])
        values["airborne"] = jnp.sum(record["hops"])
        flags = {}
        if self.n_T:
            total = 0.0
            for k in "ECL":
                power = thermal.coil(params, f"{k}_").P_el
                energy = power * integral(traj.signals[f"heat_{k}"], traj.t)
                for link in range(n - 1):
                    values[f"energy_{k}{link + 1}"] = energy[link]
                total = total + jnp.sum(energy)
            values["energy"] = total
            moved = travel > 0
            weight = jnp.sum(mass) * G_GRAVITY * jnp.where(moved, travel, 1.0)
            values["cost_of_transport"] = jnp.where(moved, total / weight, jnp.nan)
            flags["moved"] = moved
            peaks, reached = thermal.transition_metrics(traj.signals, ELEMENTS)
            values.update(peaks)
            flags.update(reached)
        skip = {"cost_of_transport", "t_roll"} | {f"t_90_{i + 1}" for i in range(n)}
        finite = [v for k, v in values.items() if k not in skip]
        flags["ok"] = jnp.all(jnp.isfinite(jnp.array(finite)))
        if self.lifts_something:
            flags["reached"] = jnp.isfinite(values["t_roll"])
        return values, flags

    def summary(self, params, traj) -> dict:
        """The metrics for summary.json: per-segment ones as lists, non-finite ones
        null. When the run is not ok (Trajectory.ok: it diverged or left its envelope)
        every metric read from its states is null and so are the flags read from them
        (`moved`, `reached`), `flags.ok` false, as the lift's: a diverged run's
        "displacement" of 1e20 m or its segments "passing 90 deg" would mislead. The
        heaters' energies stay: they are the programme's signals, not the states'."""
        values, flags = self.metrics(params, traj)
        n = self.n_segments
        run_ok = bool(traj.ok)

        def plain(v):
            v = float(v)
            return v if math.isfinite(v) else None

        def of_states(v):  # read from the trajectory: null where the run is not ok
            return plain(v) if run_ok else None

        out = {
            "displacement": of_states(values["displacement"]),
            "mean_speed": of_states(values["mean_speed"]),
            "t_roll": of_states(values["t_roll"]),
            "displacement_per_segment": [
                of_states(values[f"displacement_{i}"]) for i in range(1, n + 1)
            ],
            "peak_angle_per_segment": [
                of_states(values[f"peak_angle_{i}"]) for i in range(1, n + 1)
            ],
            "t_90_per_segment": [of_states(values[f"t_90_{i}"]) for i in range(1, n + 1)],
            "contact_losses": int(values["contact_losses"]) if run_ok else None,
            "airborne": int(values["airborne"]) if run_ok else None,
        }
        if self.n_T:
            out["energy"] = plain(values["energy"])
            out["energy_per_heater"] = {
                k[len("energy_") :]: plain(v)
                for k, v in values.items()
                if k.startswith("energy_")
            }
            out["cost_of_transport"] = of_states(values["cost_of_transport"])
            out["peak_activation"] = {
                k: of_states(values[f"peak_activation_{k}"]) for k, _ in ELEMENTS
            }
        out["flags"] = {k: bool(v) if run_ok else None for k, v in flags.items()}
        out["flags"]["ok"] = run_ok and bool(flags["ok"])
        spans, complete = self._spans(params, float(traj.t[-1]))
        out["programme"] = {
            "title": self.programme.title,
            "periodic": self.programme.periodic,
            "phases": [{"name": name, "start": t0, "end": t1} for t0, t1, name in spans],
            "all_phases_listed": complete,
        }
        return out

    def headline(self, summary: dict) -> str:
        moved = summary["displacement"]  # None where the run is not ok or not finite
        shown = (
            "no distance reported (the run is not ok)"
            if moved is None
            else f"centre of mass moved {fixed(moved)} m"
        )
        text = f"planar, {self.activation}: {shown}"
        rolled = [
            (i + 1, t) for i, t in enumerate(summary["t_90_per_segment"]) if t is not None
        ]
        if rolled:
            text += "; " + ", ".join(
                f"segment {i} passed 90° at {t:.3f} s" for i, t in rolled
            )
        if summary.get("energy") is not None:
            text += f"; Joule energy {summary['energy']:.2f} J"
        return text

    def _spans(self, params, t_end):
        """Played phases (start, end, name) up to t_end, s (periodic ones repeated), the
        first MAX_SPANS of them, and whether that is all of them."""
        spans = self.programme.spans(
            float(params.t_phase), [float(f) for f in params.phase_durations()]
        )
        if self.programme.periodic:
            period = spans[-1][1]
            # enough repeats for MAX_SPANS phases; a period that rounds to 0 plays
            # infinitely many
            cap = math.ceil(MAX_SPANS / len(spans)) + 1
            repeats = (
                cap if period <= 0 or t_end / period > cap else math.ceil(t_end / period)
            )
            spans = [
                (a + k * period, b + k * period, s)
                for k in range(repeats)
                for a, b, s in spans
            ]
        played = [s for s in spans if s[0] < t_end]
        return played[:MAX_SPANS], len(played) <= MAX_SPANS

    def panels(self, params, traj) -> list[Panel]:
        """Signals; x, z and theta of every segment, the programme's phases shaded;
        temperatures in thermal mode."""
        n = self.n_segments
        sig = {k: np.asarray(v) for k, v in traj.signals.items()}
        spans, complete = self._spans(params, float(traj.t[-1]))
        spans = tuple(spans)
        # beyond MAX_SPANS phases the shading stops: say where, lest it read as the end
        shaded = (
            "" if complete else f"the first {MAX_SPANS:,} phases, to {spans[-1][1]:.3g} s"
        )
        lanes = [Line(f"magnet {i + 1}", sig["magnets"][:, i]) for i in range(n)]
        for link in range(n - 1):
            for k, what in (("E", "expander"), ("C", "contractor"), ("L", "lift")):
                if np.any(sig[f"heat_{k}"][:, link] > 1e-3):
                    lanes.append(Line(f"{what} {link + 1}", sig[f"heat_{k}"][:, link]))
        x, z, th = (np.asarray(a) for a in self._split_q(traj))
        seg = range(n)
        panels = [
            Panel(
                "A. Magnet and heater signals (each lane 0 to 1)",
                "on / off",
                tuple(lanes),
                lanes=True,
            ),
            Panel(
                "B. Horizontal position of each segment's centre of mass",
                "x (m)",
                tuple(Line(f"segment {i + 1}", x[:, i]) for i in seg),
                spans=spans,
                spans_note=shaded,
            ),
            Panel(
                "C. Height of each segment's centre of mass",
                "z (m)",
                tuple(Line(f"segment {i + 1}", z[:, i]) for i in seg),
                spans=spans,
                spans_note=shaded,
            ),
        ]
        points = []
        ok = bool(traj.ok)  # not ok: summary.json reports no t_90, nor does the figure
        for i in seg:
            t90, found = (float(v) for v in time_to_tilt(traj, n, i))
            if found and ok:
                sign = (
                    -1.0 if th[np.searchsorted(np.asarray(traj.t), t90) - 1, i] < 0 else 1
                )
                # the label names the angle the marker sits at: theta is counter-
                # clockwise, so a rear segment rolling forwards passes -90° ("90°"
                # beside a marker at -90° until 2026-12-25)
                angle = 90.0 * sign
                points.append(
                    (t90, angle, f"segment {i + 1}: θ = {angle:g}° at {t90:.3f} s")
                )
        panels.append(
            Panel(
                "D. Angle of each segment (counter-clockwise)"
                + ("" if ok else " (run not ok: t_90 not reported)"),
                "θ (deg)",
                tuple(Line(f"segment {i + 1}", np.degrees(th[:, i])) for i in seg),
                hlines=((90.0, "±90°"), (-90.0, "")) if points else (),
                points=tuple(points),
                spans=spans,
                spans_note=shaded,
            )
        )
        if self.n_T:
            levels = thermal.transition_levels(params, ELEMENTS)
            title = "E. SMA element temperatures"
            panels.append(temperature_panel(self, traj, title, levels))
        return panels

    def scene(self, params, traj, frame_times) -> Scene:
        """Boxes, crawl links (expander below, contractor above), lift tendons."""
        n = self.n_segments
        t = np.asarray(traj.t)
        ft = np.asarray(frame_times, float)

        def at(a):  # (N+1, k) -> (F, k)
            a = np.asarray(a)
            return np.stack([np.interp(ft, t, a[:, j]) for j in range(a.shape[1])], 1)

        q = at(traj.q)
        x, z, th = q[:, :n], q[:, n : 2 * n], q[:, 2 * n :]
        L, H = float(params.length), float(params.height)
        c, s = np.cos(th), np.sin(th)

        def point(bx, bz, i):  # body point of segment i -> (F, 2)
            return np.stack(
                [
                    x[:, i] + c[:, i] * bx - s[:, i] * bz,
                    z[:, i] + s[:, i] * bx + c[:, i] * bz,
                ],
                -1,
            )

        outline = ((L / 2, -H / 2), (L / 2, H / 2), (-L / 2, H / 2), (-L / 2, -H / 2))
        bodies = np.stack(
            [np.stack([point(bx, bz, i) for bx, bz in outline], 1) for i in range(n)], 1
        )
        sig = {k: at(v) for k, v in traj.signals.items()}
        springs = []
        h_a = float(params.h_a)
        for link in range(n - 1):
            for k, frac in (("E", 0.3), ("C", 0.7)):
                bz = -H / 2 + h_a + frac * (H - h_a)
                ends = np.stack([point(-L / 2, bz, link), point(L / 2, bz, link + 1)], 1)
                springs.append(
                    Spring(
                        f"{'expander' if k == 'E' else 'contractor'} {link + 1}",
                        ends,
                        sig[f"a_{k}"][:, link],
                        2.0,
                    )
                )
            ends = np.stack([point(-L / 2, H / 2, link), point(L / 2, H / 2, link + 1)], 1)
            springs.append(
                Spring(f"lift tendon {link + 1}", ends, sig["a_L"][:, link], 1.5)
            )
        return Scene(
            ft, bodies, sig["magnets"], tuple(springs), 0.0, f"planar, {self.activation}"
        )

    @classmethod
    def gradcheck_cases(cls) -> list[GradCase]:
        from .programme import Programme, phase

        # a crawl stroke, then the rear segment lifting (0.4 s: mid-roll)
        prog = Programme.from_blocks(
            [
                (
                    [
                        phase("stroke", 0.15, 2, magnets=[2], expanders=[1]),
                        phase("lift", 1.0, 2, magnets=[1], lifts=[1]),
                    ],
                    1,
                )
            ]
        )
        # I_cm and the phase durations given explicitly: their default 0 ("the box's",
        # "the programme's") is not differentiable
        box = cls.params_type()
        box_I = box.m * (box.length**2 + box.height**2) / 12

        def params(**values):
            return cls.params_type(I_cm=box_I, phase_1=0.15, phase_2=1.0, **values)

        return [
            GradCase(
                "planar instant",
                cls(2, "instant", prog),
                params(delta_C=-0.02),
                0.4,
                planar_metric,
            ),
            GradCase(
                "planar thermal",
                cls(2, "thermal", prog),
                params(delta_E=0.01, delta_C=-0.01),
                0.4,
                planar_metric,
            ),
        ]
