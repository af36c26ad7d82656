"""Independent numpy/scipy implementation of docs/model.md (instant mode).

Written from the spec's equations, not from caterjax's code, and integrated with scipy's
Radau at tight tolerance; the tests compare caterjax against it.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.integrate import odeint, solve_ivp
from scipy.special import expit

G = 9.81


def box(t, t_on, t_off, period, w):
    tau = np.mod(t, period)
    return sum(
        expit((tau + k * period - t_on) / w) - expit((tau + k * period - t_off) / w)
        for k in (-1, 0, 1)
    )


def sp(z):
    """Softplus ln(1 + e^z), overflow-free."""
    return np.logaddexp(0.0, z)


def stops(p: dict, e, de):
    """Stroke stops of the links (docs/model.md, "Link force and stroke limits")."""
    s = p["s_s"]
    lo, hi = (p["e_min"] - e) / s, (e - p["e_max"]) / s
    return p["k_s"] * s * (sp(lo) - sp(hi)) - p["c_s"] * de * (expit(lo) + expit(hi))


def crawl_rhs(p: dict, n: int):
    """Right-hand side of the n-segment wave-gait crawl, state (x_1..x_n, v_1..v_n)."""
    T = p["t_phase"]
    period = n * T

    def rhs(t, y):
        x, v = y[:n], y[n:]
        # wave gait: in phase k segment k is free, link k's expander and link k-1's
        # contractor are heated
        win = np.array([box(t, k * T, (k + 1) * T, period, p["w"]) for k in range(n)])
        s = 1.0 - win  # magnet on except in its own phase (sum of windows ~ 1)
        s = np.array([sum(win[j] for j in range(n) if j != i) for i in range(n)])
        a_E = win[: n - 1]
        a_C = win[1:n]
        k_E = p["k_E_cold"] + a_E * (p["k_E_hot"] - p["k_E_cold"])
        k_C = p["k_C_cold"] + a_C * (p["k_C_hot"] - p["k_C_cold"])
        e = x[:-1] - x[1:]
        de = v[:-1] - v[1:]
        F = (
            -k_E * (e - a_E * p["delta_E"])
            - k_C * (e - a_C * p["delta_C"])
            - p["b"] * de
            + stops(p, e, de)
        )
        mu = p["mu_off"] + (p["mu_on"] - p["mu_off"]) * s
        R = mu * p["m"] * G * np.tanh(v / p["v_s"])
        net = np.append(F, 0.0) - np.insert(F, 0, 0.0)
        return np.concatenate([v, (net - R) / p["m"]])

    return rhs


def lift_rhs(p: dict):
    """Right-hand side of the instant lift model, state (phi, omega)."""

    def rhs(t, y):
        phi, om = y
        h = expit(t / p["w"]) - expit((t - p["t_heat"]) / p["w"])
        s = expit((t - p["t_heat"]) / p["w"])
        fs = p["phi_s"]
        floor = p["k_f"] * fs * (sp(-phi / fs) - sp((phi - np.pi) / fs)) - p["c_f"] * om * (
            expit(-phi / fs) + expit((phi - np.pi) / fs)
        )
        M = (
            p["M_max"] * h
            - p["b_r"] * om
            - p["m"] * G * p["R"] * np.cos(phi)
            + floor
            - p["M_mag"] * s
        )
        return [om, M / p["I"]]

    return rhs


def solve(rhs, y0, t_end, t_eval=None, rtol=1e-10, atol=1e-12, method="Radau"):
    """scipy's solve_ivp at a tight tolerance (Radau; `method="LSODA"` is 10-20x faster
    on these Python-float right-hand sides and agrees with Radau to 3e-10 m on the
    crawl, measured; `samples` is the same LSODA 5x faster again)."""
    sol = solve_ivp(
        rhs,
        (0.0, t_end),
        y0,
        method=method,
        rtol=rtol,
        atol=atol,
        t_eval=t_eval,
        dense_output=True,
    )
    assert sol.success, sol.message
    return sol


def samples(rhs, y0, t, rtol=1e-10, atol=1e-12, jac=None):
    """The state at the sample times t (s, increasing, from 0), shape (len(t), n_state):
    ODEPACK's LSODA through scipy's odeint at a tight tolerance. It is the method of
    solve_ivp's "LSODA" with far less Python around each step: on a 6 s crawl 0.17 s
    against 0.86 s (17,000 right-hand sides either way), and within 6e-10 m of Radau at
    rtol 1e-10 there (measured 2026-12-18). rhs(t, y) as for `solve`."""
    t = np.asarray(t, dtype=float)
    start = t[0] != 0.0  # odeint starts at its first time
    times = np.concatenate([[0.0], t]) if start else t
    dfun = None if jac is None else (lambda y, s: jac(s, y))
    y, info = odeint(
        lambda y, s: rhs(s, y), np.asarray(y0, dtype=float), times, Dfun=dfun,
        rtol=rtol, atol=atol, mxstep=1_000_000, full_output=True,
    )  # fmt: skip
    assert info["message"] == "Integration successful.", info["message"]
    return y[1:] if start else y


def coil(p: dict, prefix: str) -> dict:
    """docs/model.md: derived properties of one coil spring, from its geometry."""
    d, D_o, n_c = p[prefix + "d"], p[prefix + "D_o"], p[prefix + "n_c"]
    D = D_o - d
    L_w = np.pi * D * n_c
    A = np.pi * d**2 / 4
    m_w = p["rho"] * A * L_w
    R_w = p["rho_e"] * L_w / A
    shape = d**4 / (8 * D**3 * n_c)
    return {
        "m_w": m_w,
        "C": m_w * p["c_p"],
        "G": p["h_c"] * np.pi * d * L_w,
        "R_w": R_w,
        "P_el": p["V"] ** 2 * R_w / (R_w + p["R_s"]) ** 2,
        "k_cold": p["G_M"] * shape,
        "k_hot": p["G_A"] * shape,
    }


def lift_thermal_rhs(p: dict):
    """Right-hand side of the thermal lift model (spec 3 and 4), state (phi, omega, T)."""
    c = coil(p, "L_")
    mechanics = lift_rhs(p)

    def rhs(t, y):
        phi, om, T = y
        h = expit(t / p["w"]) - expit((t - p["t_heat"]) / p["w"])
        a = expit((T - p["L_T_tr"]) / p["w_T"])
        da_dT = a * (1 - a) / p["w_T"]
        dT = (c["P_el"] * h - c["G"] * (T - p["T_amb"])) / (
            c["C"] + c["m_w"] * p["L_lat"] * da_dT
        )
        # the instant model's moment M_max h(t) is replaced by M_max a(T)
        _, dom = mechanics(t, [phi, om])
        dom += p["M_max"] * (a - h) / p["I"]
        return [om, dom, dT]

    return rhs


def crawl_thermal_rhs(p: dict, n: int):
    """Right-hand side of the n-segment wave-gait crawl with thermal activation (spec
    2 and 4), state (x_1..x_n, v_1..v_n, T_E1..T_E(n-1), T_C1..T_C(n-1)), on Python
    floats as `crawl_rhs_fast`. Each element's temperature follows its heater signal
    (link k's expander heated in phase k, its contractor in phase k + 1); its
    activation a = sigmoid((T - T_tr) / w_T) sets both its stiffness, between the coil's
    cold and hot values, and its stroke a delta."""
    T, w = p["t_phase"], p["w"]
    period = n * T
    m = np.broadcast_to(np.asarray(p["m"], float), (n,)).tolist()
    elements = {
        name: (coil(p, name + "_"), p[name + "_T_tr"], p["delta_" + name])
        for name in ("E", "C")
    }
    b, v_s, w_T, T_amb, L_lat = p["b"], p["v_s"], p["w_T"], p["T_amb"], p["L_lat"]
    k_s, c_s, s_s, e_min, e_max = p["k_s"], p["c_s"], p["s_s"], p["e_min"], p["e_max"]
    mu_off, mu_on = p["mu_off"], p["mu_on"]

    def element(name, temperature, heater, e):
        """(force pushing the segments apart (N), dT/dt (K/s)) of one element."""
        c, T_tr, delta = elements[name]
        a = _expit((temperature - T_tr) / w_T)
        capacity = c["C"] + c["m_w"] * L_lat * a * (1 - a) / w_T
        rate = (c["P_el"] * heater - c["G"] * (temperature - T_amb)) / capacity
        k = c["k_cold"] + a * (c["k_hot"] - c["k_cold"])
        return -k * (e - a * delta), rate

    def rhs(t, y):
        y = y.tolist()
        x, v = y[:n], y[n : 2 * n]
        T_E, T_C = y[2 * n : 3 * n - 1], y[3 * n - 1 :]
        win = [_box(t % period, k * T, (k + 1) * T, period, w) for k in range(n)]
        total = sum(win)
        F, rate_E, rate_C = [], [], []
        for k in range(n - 1):
            e, de = x[k] - x[k + 1], v[k] - v[k + 1]
            f_E, r_E = element("E", T_E[k], win[k], e)
            f_C, r_C = element("C", T_C[k], win[k + 1], e)
            lo, hi = (e_min - e) / s_s, (e - e_max) / s_s
            stop = k_s * s_s * (_sp(lo) - _sp(hi)) - c_s * de * (_expit(lo) + _expit(hi))
            F.append(f_E + f_C - b * de + stop)
            rate_E.append(r_E)
            rate_C.append(r_C)
        acc = []
        for i in range(n):
            mu = mu_off + (mu_on - mu_off) * (total - win[i])
            net = (F[i] if i < n - 1 else 0.0) - (F[i - 1] if i > 0 else 0.0)
            acc.append((net - mu * m[i] * G * math.tanh(v[i] / v_s)) / m[i])
        return np.array(v + acc + rate_E + rate_C)

    return rhs


def _expit(z):
    if z >= 0:
        return 1.0 / (1.0 + math.exp(-z))
    e = math.exp(z)
    return e / (1.0 + e)


def _sp(z):
    return max(z, 0.0) + math.log1p(math.exp(-abs(z)))


def _box(tau, t_on, t_off, period, w):
    """`box` on Python floats, tau = t mod period."""
    return sum(
        _expit((tau + k * period - t_on) / w) - _expit((tau + k * period - t_off) / w)
        for k in (-1, 0, 1)
    )


def crawl_rhs_fast(p: dict, n: int):
    """crawl_rhs (the same equations) on Python floats: about 5x faster, for the many
    Radau references of tests/test_error_estimate.py and the benchmark; checked equal
    to crawl_rhs there."""
    T, w = p["t_phase"], p["w"]
    period = n * T
    m = np.broadcast_to(np.asarray(p["m"], float), (n,)).tolist()
    kEc, kEh, kCc, kCh = p["k_E_cold"], p["k_E_hot"], p["k_C_cold"], p["k_C_hot"]
    dE, dC, b, v_s = p["delta_E"], p["delta_C"], p["b"], p["v_s"]
    k_s, c_s, s_s, e_min, e_max = p["k_s"], p["c_s"], p["s_s"], p["e_min"], p["e_max"]
    mu_off, mu_on = p["mu_off"], p["mu_on"]

    def rhs(t, y):
        x, v = y[:n].tolist(), y[n:].tolist()
        tau = t % period
        win = [_box(tau, k * T, (k + 1) * T, period, w) for k in range(n)]
        total = sum(win)
        F = []
        for k in range(n - 1):
            a_E, a_C = win[k], win[k + 1]
            e, de = x[k] - x[k + 1], v[k] - v[k + 1]
            lo, hi = (e_min - e) / s_s, (e - e_max) / s_s
            stop = k_s * s_s * (_sp(lo) - _sp(hi)) - c_s * de * (_expit(lo) + _expit(hi))
            F.append(
                -(kEc + a_E * (kEh - kEc)) * (e - a_E * dE)
                - (kCc + a_C * (kCh - kCc)) * (e - a_C * dC)
                - b * de
                + stop
            )
        acc = []
        for i in range(n):
            mu = mu_off + (mu_on - mu_off) * (total - win[i])
            net = (F[i] if i < n - 1 else 0.0) - (F[i - 1] if i > 0 else 0.0)
            acc.append((net - mu * m[i] * G * math.tanh(v[i] / v_s)) / m[i])
        return np.array(v + acc)

    return rhs
