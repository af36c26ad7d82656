"""Independent right-hand side of the planar model (docs/planar.md), for scipy.

Written from the equations in docs/planar.md with explicit loops over segments,
links and corners (instant activation, a programme played once), not from
caterjax/models/planar/. Flat state y = (x_1..x_n, z_1..z_n, th_1..th_n, vx, vz, om).
JAX is used only to jit the function and to give Radau an exact Jacobian.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from scipy.integrate import solve_ivp

G = 9.81


def sig(z):
    return jax.nn.sigmoid(z)


def sp(z):
    return jnp.logaddexp(0.0, z)


def signals(t, p, table):
    """table: list of (duration_in_t_phase, magnets, expanders, contractors, lifts)."""
    edges = np.concatenate([[0.0], np.cumsum([row[0] for row in table])]) * p["t_phase"]
    n = len(table[0][1])
    mag = [0.0] * n
    heat = {k: [0.0] * (n - 1) for k in ("E", "C", "L")}
    for k, row in enumerate(table):
        win = sig((t - edges[k]) / p["w"]) - sig((t - edges[k + 1]) / p["w"])
        for i in range(n):
            mag[i] = mag[i] + row[1][i] * win
        for j, name in enumerate("ECL"):
            for l_ in range(n - 1):
                heat[name][l_] = heat[name][l_] + row[2 + j][l_] * win
    return mag, heat


def planar_rhs(p: dict, n: int, table):
    m, L, H = p["m"], p["length"], p["height"]
    I = p["I_cm"] if p["I_cm"] > 0 else m * (L * L + H * H) / 12  # noqa: E741
    corners = [(L / 2, -H / 2), (-L / 2, -H / 2), (L / 2, H / 2), (-L / 2, H / 2)]

    def world(th, b):
        c, s = jnp.cos(th), jnp.sin(th)
        return c * b[0] - s * b[1], s * b[0] + c * b[1]

    def rhs(t, y):
        x, z, th = y[:n], y[n : 2 * n], y[2 * n : 3 * n]
        vx, vz, om = y[3 * n : 4 * n], y[4 * n : 5 * n], y[5 * n :]
        mag, heat = signals(t, p, table)
        Fx = [0.0] * n
        Fz = [0.0] * n
        tau = [0.0] * n
        for i in range(n):
            Fz[i] = Fz[i] - m * G - p["F_mag"] * mag[i]
            for b in corners:
                rx, rz = world(th[i], b)
                gap = z[i] + rz
                N = p["k_n"] * p["s_n"] * sp(-gap / p["s_n"])
                Nd = -p["c_n"] * sig(-gap / p["s_n"]) * (vz[i] + om[i] * rx)
                Ft = -p["mu"] * N * jnp.tanh((vx[i] - om[i] * rz) / p["v_s"])
                Fx[i] = Fx[i] + Ft
                Fz[i] = Fz[i] + N + Nd
                tau[i] = tau[i] + rx * (N + Nd) - rz * Ft
        for l_ in range(n - 1):
            a, r = l_, l_ + 1  # front and rear segment of the link
            rPx, rPz = world(th[a], (-L / 2, -H / 2 + p["h_a"]))
            rQx, rQz = world(th[r], (L / 2, -H / 2 + p["h_a"]))
            dx = x[a] + rPx - x[r] - rQx
            dz = z[a] + rPz - z[r] - rQz
            d = jnp.sqrt(dx * dx + dz * dz + 1e-18)
            ux, uz = dx / d, dz / d
            e = d - p["gap"]
            vPx, vPz = vx[a] - om[a] * rPz, vz[a] + om[a] * rPx
            vQx, vQz = vx[r] - om[r] * rQz, vz[r] + om[r] * rQx
            de = ux * (vPx - vQx) + uz * (vPz - vQz)
            aE, aC, aL = heat["E"][l_], heat["C"][l_], heat["L"][l_]
            kE = p["k_E_cold"] + aE * (p["k_E_hot"] - p["k_E_cold"])
            kC = p["k_C_cold"] + aC * (p["k_C_hot"] - p["k_C_cold"])
            kL = p["k_L_cold"] + aL * (p["k_L_hot"] - p["k_L_cold"])
            ss = p["s_s"]
            f = (
                -kE * (e - aE * p["delta_E"])
                - kC * (e - aC * p["delta_C"])
                - p["b"] * de
                + p["k_s"] * ss * (sp((p["e_min"] - e) / ss) - sp((e - p["e_max"]) / ss))
                - p["c_s"] * de * (sig((p["e_min"] - e) / ss) + sig((e - p["e_max"]) / ss))
            )
            Fx[a] = Fx[a] + f * ux
            Fz[a] = Fz[a] + f * uz
            tau[a] = tau[a] + rPx * f * uz - rPz * f * ux
            Fx[r] = Fx[r] - f * ux
            Fz[r] = Fz[r] - f * uz
            tau[r] = tau[r] - (rQx * f * uz - rQz * f * ux)
            e_L = p["R_t"] * (th[r] - th[a])
            T = kL * p["s_t"] * sp((e_L - aL * p["delta_L"]) / p["s_t"])
            M = p["R_t"] * T + p["b_r"] * (om[r] - om[a])
            tau[a] = tau[a] + M
            tau[r] = tau[r] - M
        acc = [F / m for F in Fx] + [F / m for F in Fz] + [T_ / I for T_ in tau]
        return jnp.concatenate([y[3 * n :], jnp.stack(acc)])

    return rhs


def radau(p, n, table, y0, t_end, rtol=1e-10, atol=1e-12):
    f = jax.jit(planar_rhs(p, n, table))
    jac = jax.jit(jax.jacfwd(f, argnums=1))
    sol = solve_ivp(
        lambda t, y: np.asarray(f(t, y)),
        (0.0, t_end),
        np.asarray(y0, dtype=float),
        method="Radau",
        rtol=rtol,
        atol=atol,
        jac=lambda t, y: np.asarray(jac(t, y)),
        dense_output=True,
    )
    assert sol.success, sol.message
    return sol
