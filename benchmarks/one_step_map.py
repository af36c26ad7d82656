"""The one-step map of exact_flow's variants on the frictionless link: phase, gain and
local error against the exact map.

    python benchmarks/one_step_map.py [--variant NAME]

(a few seconds; needs no extra.)

On the undamped, frictionless two-segment chain (masses M1, M2, both springs K) each
step is linear in the state z = (q, v), z -> M z, and the exact map is exp(h A). On
its oscillating mode (x = omega h) M turns by theta and scales by |lambda|; printed at
two steps, (theta - x) / x^3 and / x^5 and (|lambda| - 1) / x^4 show the leading
coefficients of the phase and gain errors, and the largest entry of M - exp(h A)
(velocities scaled by 1 / omega), over x^3, the order of the local error: constant
for a step second order locally, halving with h for a third-order one.
docs/numerics_log.md (xxii): the shipped step -1/48 x^3 and -1/32 x^4; the phase
correction of (xx) 67/5760 x^5 and -1/32 x^4, local error still x^3; Hermite on the
sliding positions with the midpoint at 1/6 1/480 x^5 and -1/48 x^4, local error x^4.
"""

from __future__ import annotations

import argparse
import math

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402
from scheme_variants import VARIANTS  # noqa: E402

import caterjax as cj  # noqa: E402
from caterjax.models.state import State  # noqa: E402

M1, M2, K = 0.2, 0.3, 10.0  # kg, kg, N/m (tests/test_crawl.py's oscillator)
STEPS = (5e-3, 2.5e-3)  # s
# a state with both segments sliding (|v| > 3 v_s, for the variants that ask)
AT = jnp.array([0.01, -0.02, 0.1, 0.3])
PARAMS = cj.CrawlParams(
    m=np.array([M1, M2]), mu_off=0.0, mu_on=0.0, delta_E=0.0, delta_C=0.0, b=0.0,
    k_E_cold=K, k_E_hot=K, k_C_cold=K, k_C_hot=K,
)  # fmt: skip
OMEGA = math.sqrt(2 * K / (M1 * M2 / (M1 + M2)))  # rad/s, the link's frequency


def step_map(scheme, h: float) -> np.ndarray:
    """The (4, 4) Jacobian of one step of `scheme` of size h (s) at AT."""

    def step(z):
        start = State(z[:2], z[2:], jnp.zeros(0))
        traj = cj.simulate(cj.CrawlModel(), PARAMS, h, h, initial=start, scheme=scheme)
        return jnp.concatenate([traj.q[-1], traj.v[-1]])

    return np.asarray(jax.jacfwd(step)(AT))


def exact_map(h: float) -> np.ndarray:
    """exp(h A), A the chain's linear vector field (from the model's own rates)."""
    model = cj.CrawlModel()

    def field(z):
        state = State(z[:2], z[2:], jnp.zeros(0))
        return jnp.concatenate(
            [z[2:], model.explicit_rates(model.drive(0.0, PARAMS), state, PARAMS)[0]]
        )

    return np.asarray(jax.scipy.linalg.expm(h * jax.jacfwd(field)(AT)))


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--variant", action="append", choices=tuple(VARIANTS))
    args = parser.parse_args()
    scale = np.diag([1.0, 1.0, OMEGA, OMEGA])  # velocities in units of omega
    print(
        f"{'variant':56s}{'x':>7s}{'phase/x^3':>11s}{'phase/x^5':>11s}{'gain/x^4':>10s}{'local/x^3':>11s}"
    )
    exact = {h: exact_map(h) for h in STEPS}
    for name in args.variant or VARIANTS:
        for h in STEPS:
            step = step_map(VARIANTS[name], h)
            eig = np.linalg.eigvals(step)
            mode = eig[np.argmax(np.abs(eig.imag))]
            x = OMEGA * h
            phase = np.angle(mode) - x
            local = np.abs(np.linalg.solve(scale, (step - exact[h]) @ scale)).max()
            print(
                f"{name:56s}{x:7.4f}{phase / x**3:+11.5f}{phase / x**5:+11.4f}"
                f"{(abs(mode) - 1) / x**4:+10.5f}{local / x**3:11.5f}"
            )


if __name__ == "__main__":
    main()
