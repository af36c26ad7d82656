"""The planar body (docs/planar.md): reductions to the crawl and lift models, accuracy
against scipy on the shipped programme, vmap and batching (its gradients in every parameter:
tests/test_gradcheck.py).

Compiled programs are shared through module-scoped fixtures and horizons are short.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import planar_reference
import pytest
import reference

import caterjax
from caterjax import CrawlModel, CrawlParams, LiftModel, LiftParams
from caterjax.io.programme import load_programme
from caterjax.models import thermal
from caterjax.models.planar import PlanarModel, PlanarParams, Programme, inertia, phase
from caterjax.models.planar.outputs import corner_gaps
from caterjax.models.planar.programme import roll_programme
from caterjax.models.trajectory import first_crossing

G = 9.81
ROOT = Path(__file__).resolve().parents[1]
SHIPPED = ROOT / "programmes" / "crawl_lift_roll.toml"
T_SHIPPED = 7.5  # s: three crawl cycles, then the lift and roll (from 6 s)


def split(traj, n):
    q = np.asarray(traj.q)
    return q[..., :n], q[..., n : 2 * n], q[..., 2 * n :]


def test_default_magnet_maps_to_crawl_mu_on():
    p = PlanarParams()
    assert p.mu == CrawlParams().mu_off
    assert p.mu * (p.m * G + p.F_mag) / (p.m * G) == pytest.approx(CrawlParams().mu_on)


def test_registered_and_default_programme():
    cls = caterjax.models.get("planar")
    assert cls is PlanarModel
    model = cls.from_options("instant")
    assert model.n_segments == 2 and model.programme.periodic
    assert model.run_time(PlanarParams()) is None
    played = PlanarModel(programme=load_programme(SHIPPED))
    assert played.run_time(PlanarParams()) == 14.0
    # found 2026-12-24: the length ignored the duration parameters
    assert played.run_time(PlanarParams(t_phase=2.0)) == pytest.approx(28.0)
    longer = PlanarParams(phase_1=played.programme.phases[0].duration + 1.5)
    assert played.run_time(longer) == pytest.approx(
        14.0 + 1.5 * sum(k == 0 for k in played.programme.sequence)
    )


# --- 1. crawl reduction ---------------------------------------------------------------

STIFF = dict(k_n=3e5, c_n=219.0)  # N/m, N s/m per corner: 30x the default stiffness


@pytest.mark.parametrize("n", [2, 3])
def test_crawl_reduction(n):
    """Lift tendon never heated, stiff floor: over the default 6 s crawl the x_i follow
    the 1-D chain (same gait; mu_on = mu (m g + F_mag) / (m g)) all along."""
    crawl = caterjax.simulate(CrawlModel(n), CrawlParams(), 6.0, 1e-4, save_every=100)
    traj = caterjax.simulate(
        PlanarModel(n), PlanarParams(**STIFF), 6.0, 2e-4, save_every=50
    )
    x, _, th = split(traj, n)
    assert bool(traj.ok)
    np.testing.assert_allclose(np.asarray(traj.t), np.asarray(crawl.t), atol=1e-9)
    err = np.max(np.abs(x - x[0] - np.asarray(crawl.q)))
    # The difference is the floor's response time: the normal load (so the friction)
    # lags the magnet switching, about k_n^(-1/2). Measured max over the 6 s at
    # k_n = 3e5 N/m: 2.8e-4 m (n = 2), 5.1e-4 m (n = 3); at 1e6 N/m 1.5e-4, 2.6e-4 m.
    assert err <= 1e-3, err
    assert np.max(np.abs(th)) < 1e-3  # it stays flat
    assert np.min(x[-1] - x[0]) > 0.1  # and it does crawl


# --- 2. lift reduction ----------------------------------------------------------------

L_LIFT, H_LIFT, R_T, M_MAX = 1.54, 1e-3, 1e-3, 1.9


def lift_pair(activation):
    """(planar model, planar params, matching LiftParams) in the reduction's limit
    (docs/planar.md "Lift reduction"): segment 1 anchored, segment 2 of length 2 R
    pivoting about its front-bottom corner, a constant-force tendon M_max = R_t k |d_L|.
    """
    prog = Programme.from_blocks([([phase("lift", 10.0, 2, magnets=[1], lifts=[1])], 1)])
    common = dict(
        length=L_LIFT, height=H_LIFT, b=0.0, b_r=0.033, R_t=R_T, s_t=1e-6,
        k_E_cold=1e3, k_C_cold=0.0, s_n=1e-5,
    )  # fmt: skip
    if activation == "instant":
        k = 19.0
        p = PlanarParams(k_L_cold=k, k_L_hot=k, delta_L=-M_MAX / (R_T * k), **common)
    else:
        p = PlanarParams(G_M=7.5e9, G_A=7.5e9, **common)
        k = float(thermal.coil(p, "L_").k_cold)
        p = p.replace(delta_L=-M_MAX / (R_T * k))
    r = math.hypot(L_LIFT, H_LIFT) / 2  # pivot to centre of mass
    lift = LiftParams(
        R=r, I=float(inertia(p)) + p.m * r * r, M_max=M_MAX, b_r=0.033, phi_s=1e-5
    )
    return PlanarModel(2, activation, prog), p, lift


@pytest.mark.parametrize(("activation", "t_end"), [("instant", 1.2), ("thermal", 4.5)])
def test_lift_reduction(activation, t_end):
    model, p, lift = lift_pair(activation)
    ref = caterjax.simulate(LiftModel(activation), lift, t_end, 1e-3)
    t_lift, found = caterjax.time_to_angle(ref)
    assert bool(found)
    traj = caterjax.simulate(model, p, t_end, save_every=4)
    theta2, omega2 = traj.q[:, 5], traj.v[:, 5]  # clockwise: rolling forwards
    t_planar, found = first_crossing(traj.t, -theta2, -omega2, math.pi / 2)
    assert bool(found)
    # Measured 3.6e-3 s (instant, t_90 1.0977 vs 1.1013 s) and 2.5e-3 s (thermal,
    # 4.3914 vs 4.3939 s): the remaining smooth-floor and 1 mm-thickness effects.
    assert abs(float(t_planar) - float(t_lift)) <= 1e-2
    _, _, th = split(traj, 2)
    k90 = int(np.searchsorted(np.asarray(traj.t), float(t_planar)))
    assert np.max(np.abs(th[:k90, 0])) < 1e-3  # the held segment stays put


# --- 3. the shipped programme: accuracy against LSODA, and what it does ---------------


@pytest.fixture(scope="module")
def shipped():
    """(model, params, trajectory at the default step, LSODA at its samples): T_SHIPPED."""
    prog = load_programme(SHIPPED)
    model = PlanarModel(programme=prog)
    p = PlanarParams()
    traj = caterjax.simulate(model, p, T_SHIPPED, save_every=10)
    table = [
        (ph.duration, ph.magnets, ph.expanders, ph.contractors, ph.lifts)
        for ph in (prog.phases[k] for k in prog.sequence)
    ]
    y0 = np.concatenate([np.asarray(a) for a in model.initial_state(p, jnp.float64)[:2]])
    pf = {k: float(v) for k, v in p.as_dict().items()}
    f = jax.jit(planar_reference.planar_rhs(pf, 2, table))
    jac = jax.jit(jax.jacfwd(f, argnums=1))
    ref = reference.samples(
        lambda t, y: np.asarray(f(t, y)), y0, np.asarray(traj.t),
        jac=lambda t, y: np.asarray(jac(t, y)),
    )  # fmt: skip
    return model, p, traj, ref


def test_accuracy_against_lsoda(shipped):
    """Shipped programme (3 crawl cycles, lift and roll): the default step vs LSODA."""
    _, _, traj, ref = shipped
    q = np.asarray(traj.q)
    ref = ref[:, :6]
    assert abs(ref[-1, 5] + math.pi) < 0.01  # the reference did roll over
    err_x = np.max(np.abs(q[-1, :4] - ref[-1, :4]))
    err_th = np.max(np.abs(q[-1, 4:] - ref[-1, 4:]))
    print(f"final: {err_x:.2e} m, {err_th:.2e} rad")
    assert err_x <= 1e-4 and err_th <= 1e-3
    # along the whole run, mid-roll included
    assert np.max(np.abs(q[:, :4] - ref[:, :4])) <= 1e-4
    assert np.max(np.abs(q[:, 4:] - ref[:, 4:])) <= 1e-3


def test_shipped_programme_rolls_the_rear_segment_forward(shipped):
    model, p, traj, _ = shipped
    assert bool(traj.ok)
    x, z, th = split(traj, 2)
    t = np.asarray(traj.t)
    # physical: no corner more than 2 mm into the floor, nothing flying off
    assert float(jnp.min(corner_gaps(p, z, th))) > -2e-3
    assert z.max() < p.length
    assert abs(th[-1, 1] + math.pi) < 0.02 and abs(th[-1, 0]) < 0.02
    k, k_after = np.searchsorted(t, 6.0), np.searchsorted(t, 7.4)
    jump = x[k_after, 1] - x[k, 1]  # landed ahead by about length + height
    assert abs(jump - (p.length + p.height)) < 0.02, jump
    values, flags = model.metrics(p, traj)
    assert bool(flags["ok"]) and bool(flags["reached"])
    assert 6.0 < float(values["t_90_2"]) < 7.5 and float(values["t_roll"]) == float(
        values["t_90_2"]
    )
    assert not np.isfinite(float(values["t_90_1"]))
    assert float(values["displacement"]) > 0.25
    assert int(values["airborne"]) == 0 and int(values["contact_losses"]) >= 1


def test_shipped_programme_rolls_in_thermal_mode_with_a_longer_lift_phase():
    """Thermal (Table 1 coils): the tendon heats up in seconds, so the lift phase
    (phase_3, 1.5 s in the file) is given 6 s; the rear segment then rolls over."""
    model = PlanarModel(2, "thermal", load_programme(SHIPPED))
    p = PlanarParams(phase_3=6.0)
    assert model.programme.spans(1.0, p.phase_durations())[6][1:] == (
        12.0,
        "lift and roll the rear segment",
    )
    traj = caterjax.simulate(model, p, 12.5, save_every=10)
    _, _, th = split(traj, 2)
    values, flags = model.metrics(p, traj)
    assert bool(flags["ok"]) and bool(flags["reached"])
    # measured 10.514 s: 4.5 s into the lift phase (the lift model's t_90 is 4.39 s)
    assert 6.0 < float(values["t_roll"]) < 12.0
    assert abs(th[-1, 1] + math.pi) < 0.02 and abs(th[-1, 0]) < 0.02
    assert float(values["energy_L1"]) > 0


def test_a_diverged_run_is_not_ok_and_reports_no_metrics_read_from_its_states():
    """Thermal, at a step of 1e-2 s (20x the default: floor omega dt ~ 3 to 5) the run
    diverges within 0.5 s; its metrics then say the body moved 1e20 m or more (how far
    depends on rounding) and both segments passed 90 deg. Its summary, as the lift's,
    nulls every metric read from the states and the flags read from them; the heaters'
    energies (the programme's signals) stay."""
    model, p = PlanarModel(2, "thermal"), PlanarParams()
    traj = caterjax.simulate(model, p, 0.5, 1e-2)
    assert not bool(traj.ok) and not bool(traj.checks["finite"])
    values, flags = model.metrics(p, traj)
    assert np.isfinite(float(values["t_roll"])) and bool(flags["ok"])  # the nonsense
    summary = model.summary(p, traj)
    for key in ("displacement", "mean_speed", "t_roll", "contact_losses", "airborne"):
        assert summary[key] is None, key
    assert summary["cost_of_transport"] is None
    for key in ("displacement", "peak_angle", "t_90"):
        assert summary[f"{key}_per_segment"] == [None, None]
    transitions = {f"transition_{k}": None for k in "ECL"}
    assert summary["flags"] == {"ok": False, "moved": None, **transitions}
    assert summary["peak_activation"] == {"E": None, "C": None, "L": None}
    assert summary["energy"] == pytest.approx(float(values["energy"]), rel=1e-15)
    assert summary["energy"] > 0 and summary["energy_per_heater"]["E1"] > 0
    assert model.headline(summary) == (
        "planar, thermal: no distance reported (the run is not ok); Joule energy"
        f" {summary['energy']:.2f} J"
    )


def test_the_figure_of_a_run_that_is_not_ok_marks_no_time_to_90():
    """The same diverged run: its summary nulls t_90_per_segment, so its figure marks
    no segment passing 90 deg (until 2026-12-24 it marked both, as if they had)."""
    model, p = PlanarModel(2, "thermal"), PlanarParams()
    traj = caterjax.simulate(model, p, 0.5, 1e-2)
    assert not bool(traj.ok)
    angle = next(panel for panel in model.panels(p, traj) if "Angle" in panel.title)
    assert angle.points == ()
    assert "run not ok: t_90 not reported" in angle.title


def test_the_figure_says_when_it_shades_only_the_first_phases():
    """t_phase = 1e-4: 0.1 ms phases, 2,000 of them in 0.2 s; the figure shades the
    first 1,000 (to 0.1 s) and, since 2026-12-24, says so (it looked as if the
    programme stopped there)."""
    model, p = PlanarModel(2), PlanarParams(t_phase=1e-4)
    traj = caterjax.simulate(model, p, 0.2, 1e-3)
    notes = {panel.spans_note for panel in model.panels(p, traj) if panel.spans}
    assert notes == {"the first 1,000 phases, to 0.1 s"}
    ok = model.panels(PlanarParams(), caterjax.simulate(model, PlanarParams(), 0.2, 1e-3))
    assert {panel.spans_note for panel in ok if panel.spans} == {""}


# --- 4. batching --------------------------------------------------------

# The derivatives of this case in every parameter (a phase duration's included) are
# compared with central differences in tests/test_gradcheck.py.
CASE = PlanarModel.gradcheck_cases()[0]  # a crawl stroke, then lifting: 0.4 s


# An instant design of the roll programme (design 6 of 200 of tests/planar_space.py's
# instant box, seed 7, its values rounded) whose rolled segment, slammed down by its
# magnet after a short lift phase, goes 5.33 mm into the floor for a few ms, between the
# saved samples (measured 2026-12-25: the deepest saved corner -4.61 mm at 5 ms
# samples, -1.92 mm at 20 ms; of the 200, 2 and 4 were missed so).
SLAM = {
    "k_E_hot": 5.079, "k_C_hot": 17.025, "delta_E": 0.1075, "mu": 0.0956,
    "F_mag": 24.88, "k_L_hot": 280.779, "m": 0.1756, "t_phase": 1.059, "phase_3": 0.4038,
}  # fmt: skip


def test_the_contact_checks_see_every_step_not_only_the_saved_samples():
    """The "floor" check and the contact counts are folded over every step
    (`PlanarOutputs.monitor_start`): the slam fails "floor" whatever the save interval,
    and the record equals the fold over the samples of a run that saves every step.
    Read from the saved samples alone (a trajectory without Trajectory.monitored) the
    slam passes at 5 and 20 ms."""
    model = PlanarModel(2, "instant", roll_programme(2, cycles_before=1, cycles_after=0))
    params = PlanarParams(**SLAM)
    runs = {
        k: caterjax.simulate(model, params, 5.4, 1e-3, save_every=k) for k in (1, 5, 20)
    }
    every = runs[1].monitored
    assert float(every["deepest"]) < -5.2e-3
    sampled = model.contacts(params, dataclasses.replace(runs[1], monitored=None))
    for key in every:
        np.testing.assert_array_equal(np.asarray(sampled[key]), np.asarray(every[key]))
    for k in (5, 20):
        run = runs[k]
        assert not bool(run.checks["floor"]) and not bool(run.ok)
        assert float(run.monitored["deepest"]) == pytest.approx(
            float(every["deepest"]), rel=1e-12
        )
        only_samples = dataclasses.replace(run, monitored=None)
        assert bool(model.envelope(params, only_samples)["floor"])
    estimated = caterjax.simulate(
        model, params, 5.4, 1e-3, save_every=20, estimate_error=True
    )  # the run in lockstep with its run at twice the step (solvers.lockstep)
    assert float(estimated.monitored["deepest"]) == float(runs[20].monitored["deepest"])
    batch = caterjax.simulate_batch(
        model, params.replace(m=np.array([0.1756, 0.2])), 5.4, 1e-3, save_every=20
    )
    assert [bool(f) for f in batch.checks["floor"]] == [False, True]
    np.testing.assert_allclose(
        float(batch.monitored["deepest"][0]), float(every["deepest"]), rtol=1e-9
    )


@pytest.mark.parametrize(
    "name, values",
    [
        ("phase_1", [0.12, 0.15, 0.2]),  # the duration of the stroke, s
        # the programme's time unit: 3 designs, and as many as the played phases (2),
        # where a t_phase of shape (B,) once met the phase axis (2026-12-18)
        ("t_phase", [0.8, 1.0, 1.3]),
        ("t_phase", [0.8, 1.3]),
    ],
)
def test_vmap_and_batch_equal_a_loop(name, values):
    values = jnp.array(values)

    def run(k):
        p = CASE.params.replace(**{name: k})
        return caterjax.simulate(CASE.model, p, 0.3, save_every=40).q

    looped = np.stack([np.asarray(run(k)) for k in values])
    mapped = np.asarray(jax.vmap(run)(values))
    np.testing.assert_allclose(mapped, looped, rtol=0, atol=1e-12)
    batch = caterjax.simulate_batch(
        CASE.model, CASE.params.replace(**{name: values}), 0.3, save_every=40
    )
    assert bool(np.all(batch.ok))
    np.testing.assert_allclose(np.asarray(batch.q), looped, rtol=0, atol=1e-12)
    assert np.ptp(looped[:, -1, 0]) > 1e-4  # the parameter matters


def test_a_float32_run_stays_float32_and_near_float64():
    """With float64 enabled (as the command line has it) a float32 planar run failed in
    its scan: the corner offsets were built in float64 (found 2026-12-24; so did
    `caterjax sweep sweeps/planar_roll_time.toml --dtype float32`). Measured: final
    states 2.5e-7 m off the float64 run's over the default 6 s."""
    model, params = PlanarModel(2), PlanarParams()
    single = caterjax.simulate(model, params, 6.0, dtype=jnp.float32)
    double = caterjax.simulate(model, params, 6.0)
    assert single.q.dtype == jnp.float32 and bool(single.ok)
    gap = np.max(np.abs(np.asarray(single.q[-1], float) - np.asarray(double.q[-1])))
    assert gap <= 5e-6, gap
    batch = caterjax.simulate_batch(
        model, params.replace(k_L_hot=jnp.array([300.0, 600.0])), 1.0, dtype=jnp.float32
    )
    assert batch.q.dtype == jnp.float32 and bool(jnp.all(batch.ok))


def test_an_element_hotter_than_400_degC_or_below_ambient_is_not_ok():
    """The planar body's coils are the crawl's and the lift's, whose runs fail their
    "temperature" check above 400 degC (a NiTi spring loses its shape setting) or more
    than 1 K below ambient; the planar body had no such check, and a 2.5 s wave crawl
    at V = 40 V was ok with its contractor at 453 degC (found 2026-12-24). At 9 V (43
    degC) it passes."""
    model = PlanarModel(activation="thermal")
    hot = caterjax.simulate(model, PlanarParams(V=40.0), 2.5, save_every=20)
    assert float(jnp.max(hot.T)) > 400.0 and bool(hot.checks["finite"])
    assert not bool(hot.checks["temperature"]) and not bool(hot.ok)
    # h G / C = 2.004 for the contractor, past the explicit heating's limit of 2:
    # -76435 degC at 2 s (1.9998 at h_c = 2.225e6 stays within 3e-3 K of ambient)
    cold = caterjax.simulate(model, PlanarParams(h_c=2.23e6), 2.0, save_every=20)
    assert float(jnp.min(cold.T)) < -1e4 and bool(cold.checks["finite"])
    assert not bool(cold.checks["temperature"]) and not bool(cold.ok)
    warm = caterjax.simulate(model, PlanarParams(), 2.5, save_every=20)
    assert bool(warm.checks["temperature"]) and bool(warm.ok)
    assert "temperature" not in caterjax.simulate(PlanarModel(), PlanarParams(), 0.1).checks


def test_a_heated_coil_that_never_reaches_its_transition_is_flagged():
    """The wave gait heats the 2 mm expanders for 1 s phases: they stay below E_T_tr
    (docs/model.md 5), flagged; the lift tendon, never heated, is not."""
    model, p = PlanarModel(2, "thermal"), PlanarParams()
    traj = caterjax.simulate(model, p, 6.0, model.default_dt)
    summary = model.summary(p, traj)
    assert summary["flags"]["transition_E"] is False
    assert summary["flags"]["transition_C"] is True
    assert summary["flags"]["transition_L"] is True
    assert summary["peak_activation"]["E"] < 0.5 <= summary["peak_activation"]["C"]
