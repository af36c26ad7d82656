"""The planar body's accuracy task: random designs of the one-cycle crawl-lift-roll
programme, and their reference solves (tests/planar_reference.py, LSODA at rtol
1e-10). Shared by tests/test_planar_accuracy.py and benchmarks/planar_accuracy.py
(conftest.py puts tests/ on the path; the benchmark does too).

The programme is the first part of programmes/crawl_lift_roll.toml: one crawl cycle
(phase_1 "front moves", phase_2 "rear follows", 1 s each), the lift of the rear segment
(phase_3, 1.5 s in the file) and the settle (phase_4, 0.5 s), 2 segments, run to the
end of the longest programme in the box. The boxes (units of `caterjax params planar`):

instant (the paper preset): the crawl's box of tests/test_error_estimate.py
(k_E_hot, k_C_hot 5-20 N/m, delta_E 0.05-0.15 m, mu = mu_off 0.05-0.2), the magnet's
pull F_mag 10-25 N (5-13 m g at 0.2 kg; default 17.7 N), the lift tendon's hot
stiffness and the lift's duration over sweeps/planar_roll_time.toml's range (k_L_hot
150-600 N/m, phase_3 0.3-2 s), the mass 0.15-0.25 kg and the time unit t_phase
0.8-1.2. The tendon's moment R_t k_L_hot |delta_L| (0.15-0.6 N m) spans what lifts
the rear segment (m g length / 2, 0.11-0.18 N m) and stays below what would lift the
anchored front one (>= 0.86 N m): most designs roll over; a weak tendon on a heavy
segment, or a short lift phase, drops it back.

thermal (the prototype preset, Table 1 coils, delta_E = -delta_C = 0.01 m): the
expander stroke delta_E 0.005-0.015 m, mu 0.05-0.2, F_mag 10-25 N, m 0.15-0.22 kg,
the supply V 8.5-10 V and R_s 1-2 Ohm (the lift tests' ranges), and the lift phase
phase_3 5-7 s (the coil needs seconds to heat: the rear segment passes 90 deg about
4.5 s into a 6 s lift at the defaults, docs/planar.md section 3); t_phase = 1.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import planar_reference

from caterjax.models.planar import PlanarModel, PlanarParams
from caterjax.models.planar.programme import roll_programme

PROGRAMME = roll_programme(2, cycles_before=1, cycles_after=0)
SAMPLE = 0.02  # s, spacing of the saved samples (the error estimate compares them)

# activation: (base parameters, {name: (lower, upper)}, horizon in s)
BOXES = {
    "instant": (
        PlanarParams(),
        {
            "k_E_hot": (5.0, 20.0),
            "k_C_hot": (5.0, 20.0),
            "delta_E": (0.05, 0.15),
            "mu": (0.05, 0.2),
            "F_mag": (10.0, 25.0),
            "k_L_hot": (150.0, 600.0),
            "m": (0.15, 0.25),
            "t_phase": (0.8, 1.2),
            "phase_3": (0.3, 2.0),
        },
        1.2 * (1.0 + 1.0 + 2.0 + 0.5),
    ),
    "thermal": (
        PlanarParams(delta_E=0.010, delta_C=-0.010),
        {
            "delta_E": (0.005, 0.015),
            "mu": (0.05, 0.2),
            "F_mag": (10.0, 25.0),
            "m": (0.15, 0.22),
            "V": (8.5, 10.0),
            "R_s": (1.0, 2.0),
            "phase_3": (5.0, 7.0),
        },
        1.0 + 1.0 + 7.0 + 0.5,
    ),
}


def model(activation: str) -> PlanarModel:
    return PlanarModel(2, activation, PROGRAMME)


def designs(activation: str, n: int, seed: int) -> dict:
    """n random designs of the box: {name: (n,) array}, each uniform in its range."""
    rng = np.random.default_rng(seed)
    box = BOXES[activation][1]
    return {k: rng.uniform(lo, hi, n) for k, (lo, hi) in box.items()}


def design(values: dict, i: int) -> dict:
    """Design i of `designs`' output, {name: float}."""
    return {k: float(v[i]) for k, v in values.items()}


def reference(activation: str, values: dict, t) -> np.ndarray:
    """The reference state (len(t), 12 [+ 3 temperatures]) of one design ({name:
    float}, the rest the box's base) at the sample times t (s): the same initial state
    as the model's (at rest on the floor), then tests/planar_reference.py."""
    p = BOXES[activation][0].replace(**values)
    s0 = model(activation).initial_state(p, jnp.float64)
    y0 = np.concatenate([np.asarray(s0.q), np.asarray(s0.v), np.asarray(s0.T)])
    table = [
        (ph.duration, ph.magnets, ph.expanders, ph.contractors, ph.lifts)
        for ph in (PROGRAMME.phases[k] for k in PROGRAMME.sequence)
    ]
    given = p.phase_durations()
    durations = [
        float(given[k]) if float(given[k]) > 0 else PROGRAMME.phases[k].duration
        for k in PROGRAMME.sequence
    ]
    pf = {k: float(np.asarray(v)) for k, v in p.as_dict().items()}
    thermal = activation == "thermal"
    return planar_reference.samples(pf, 2, table, y0, t, thermal, durations)
