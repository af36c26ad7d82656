"""Independent right-hand side of the planar model (docs/planar.md), for scipy.

Written from the equations in docs/planar.md with explicit loops over segments,
links and corners (instant or thermal activation, a programme played once), not from
caterjax/models/planar/. Flat state y = (x_1..x_n, z_1..z_n, th_1..th_n, vx, vz, om),
then in thermal mode the coil temperatures (T_E1.., T_C1.., T_L1.., degC; the coils'
equations are docs/model.md's, their derived properties tests/reference.py's `coil`).
JAX is used only to jit the function and to give the integrator an exact Jacobian;
`samples` compiles it once per programme structure with the parameters as an argument,
so many designs share one compilation (the compile takes seconds, a solve a fraction
of one).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import reference
from scipy.integrate import solve_ivp

G = 9.81


def sig(z):
    return jax.nn.sigmoid(z)


def sp(z):
    return jnp.logaddexp(0.0, z)


def signals(t, p, table):
    """table: list of (duration_in_t_phase, magnets, expanders, contractors, lifts);
    p["durations"], if given, replaces the rows' durations (in t_phase units)."""
    durations = p.get("durations", [row[0] for row in table])
    edges = jnp.concatenate([jnp.zeros(1), jnp.cumsum(jnp.asarray(durations))])
    edges = edges * p["t_phase"]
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


def planar_rhs(p: dict, n: int, table, thermal: bool = False):
    m, L, H = p["m"], p["length"], p["height"]
    I = jnp.where(p["I_cm"] > 0, p["I_cm"], m * (L * L + H * H) / 12)  # noqa: E741
    coils = {k: reference.coil(p, k + "_") for k in "ECL"} if thermal else None
    corners = [(L / 2, -H / 2), (-L / 2, -H / 2), (L / 2, H / 2), (-L / 2, H / 2)]

    def world(th, b):
        c, s = jnp.cos(th), jnp.sin(th)
        return c * b[0] - s * b[1], s * b[0] + c * b[1]

    def rhs(t, y):
        x, z, th = y[:n], y[n : 2 * n], y[2 * n : 3 * n]
        vx, vz, om = y[3 * n : 4 * n], y[4 * n : 5 * n], y[5 * n : 6 * n]
        mag, heat = signals(t, p, table)
        if thermal:  # austenite fractions from the coil temperatures, and their rates
            temps, rates, act, kk = y[6 * n :], [], {}, {}
            for j, name in enumerate("ECL"):
                c, pre = coils[name], name + "_"
                act[name], kk[name] = [], []
                for l_ in range(n - 1):
                    T_ = temps[j * (n - 1) + l_]
                    a = sig((T_ - p[pre + "T_tr"]) / p["w_T"])
                    cap = c["C"] + c["m_w"] * p["L_lat"] * a * (1 - a) / p["w_T"]
                    net = c["P_el"] * heat[name][l_] - c["G"] * (T_ - p["T_amb"])
                    rates.append(net / cap)
                    act[name].append(a)
                    kk[name].append(c["k_cold"] + a * (c["k_hot"] - c["k_cold"]))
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
            if thermal:
                aE, aC, aL = act["E"][l_], act["C"][l_], act["L"][l_]
                kE, kC, kL = kk["E"][l_], kk["C"][l_], kk["L"][l_]
            else:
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
        out = [y[3 * n : 6 * n], jnp.stack(acc)]
        return jnp.concatenate(out + [jnp.stack(rates)] if thermal else out)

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


# Compiled right-hand sides and Jacobians, by (n, the table's 0/1 rows, thermal, the
# parameters' names): each takes the parameters as one vector.
_COMPILED: dict = {}


def _compiled(n, table, thermal, names):
    key = (n, tuple(tuple(map(tuple, row[1:])) for row in table), thermal, names)
    if key not in _COMPILED:

        def f(t, y, pv):
            p = dict(zip(names, pv[: len(names)], strict=True))
            p["durations"] = pv[len(names) :]
            return planar_rhs(p, n, table, thermal)(t, y)

        _COMPILED[key] = jax.jit(f), jax.jit(jax.jacfwd(f, argnums=1))
    return _COMPILED[key]


def samples(p: dict, n: int, table, y0, t, thermal: bool = False, durations=None):
    """The state at the sample times t (s, from 0): (len(t), len(y0)), LSODA at rtol
    1e-10 (tests/reference.py `samples`). p: parameters by name as floats (scalar m);
    durations: the played phases' durations in t_phase units (default the table's)."""
    names = tuple(sorted(k for k, v in p.items() if np.ndim(v) == 0))
    if durations is None:
        durations = [row[0] for row in table]
    pv = np.array([p[k] for k in names] + list(durations), dtype=float)
    f, jac = _compiled(n, table, thermal, names)
    return reference.samples(
        lambda s, y: np.asarray(f(s, y, pv)), np.asarray(y0, dtype=float), t,
        jac=lambda s, y: np.asarray(jac(s, y, pv)),
    )  # fmt: skip
