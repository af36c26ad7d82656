"""Parameters of both models: names, units, defaults and allowed ranges in one place.

MODEL_SPEC sections 2-4. Every field is a pytree leaf (a float or an array), so any
parameter can be traced, differentiated, vmapped or fitted. Static configuration (number
of segments, activation mode, gait table, step) lives in the model and the integrator
call, never here.
"""

from __future__ import annotations

import dataclasses

import jax
import numpy as np

from ..errors import InputError, closest

G_GRAVITY = 9.81  # m/s^2, MODEL_SPEC preamble

# Allowed ranges, checked before tracing.
POSITIVE, NONNEG, NONPOS, ANY = "> 0", ">= 0", "<= 0", "finite"


def _f(default: float, unit: str, allowed: str, doc: str):
    return dataclasses.field(
        default=default, metadata={"unit": unit, "allowed": allowed, "doc": doc}
    )


class _Params:
    """Shared behaviour of the parameter pytrees."""

    @classmethod
    def names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    @classmethod
    def info(cls, name: str) -> dict:
        """Unit, allowed range and description of one parameter."""
        return dict(cls.__dataclass_fields__[name].metadata)

    def replace(self, **changes):
        """A copy with some parameters changed; unknown names raise `InputError`."""
        for name in changes:
            if name not in self.__dataclass_fields__:
                raise InputError(
                    f"unknown parameter {name!r} for {type(self).__name__}"
                    f"{closest(name, self.names())}"
                )
        return dataclasses.replace(self, **changes)

    def as_dict(self) -> dict:
        """Parameters by name (leaves as given: floats, numpy or jax arrays)."""
        return {name: getattr(self, name) for name in self.names()}

    def check(self, n_segments: int | None = None) -> None:
        """Raise `InputError` naming the first parameter that is out of range.

        Only concrete values are checked; traced values (inside jit/grad) pass through.
        `m` may be a scalar or one mass per segment (shape (n_segments,)).
        """
        for name in self.names():
            value = getattr(self, name)
            if isinstance(value, jax.core.Tracer):
                continue
            try:
                arr = np.asarray(value, dtype=float)
            except (TypeError, ValueError):
                raise InputError(
                    f"{name} = {value!r} is not allowed: it must be a number"
                ) from None
            allowed = self.info(name)["allowed"]
            if name == "m" and n_segments and arr.shape not in ((), (n_segments,)):
                raise InputError(
                    f"m has shape {arr.shape}; allowed: a scalar or one mass per "
                    f"segment, shape ({n_segments},)"
                )
            bad = ~np.isfinite(arr)
            if allowed == POSITIVE:
                bad |= ~(arr > 0)
            elif allowed == NONNEG:
                bad |= ~(arr >= 0)
            elif allowed == NONPOS:
                bad |= ~(arr <= 0)
            if np.any(bad):
                shown = arr if arr.ndim == 0 else arr[bad][0]
                unit = self.info(name)["unit"]
                raise InputError(
                    f"{name} = {float(shown)!r} is not allowed: it must be {allowed}"
                    f" (finite){' in ' + unit if unit else ''}"
                )
        for prefix in self._element_prefixes:
            d, d_o = getattr(self, prefix + "d"), getattr(self, prefix + "D_o")
            traced = isinstance(d_o, jax.core.Tracer) or isinstance(d, jax.core.Tracer)
            if not traced and np.any(np.asarray(d_o) <= np.asarray(d)):
                raise InputError(
                    f"{prefix}D_o = {float(np.max(d_o))!r} m is not allowed: the outer"
                    f" coil diameter must exceed the wire diameter {prefix}d ="
                    f" {float(np.max(d))!r} m"
                )


def _register(cls):
    cls = dataclasses.dataclass(frozen=True)(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    return jax.tree_util.register_dataclass(cls, data_fields=names, meta_fields=[])


# Thermal constants shared by all elements (MODEL_SPEC section 4).
_THERMAL_SHARED = dict(
    V=_f(9.0, "V", NONNEG, "supply voltage (Section 5)"),
    R_s=_f(1.5, "Ohm", NONNEG, "supply internal resistance, to be identified"),
    rho=_f(6450.0, "kg/m^3", POSITIVE, "NiTi density"),
    c_p=_f(460.0, "J/(kg K)", POSITIVE, "NiTi specific heat"),
    L_lat=_f(12e3, "J/kg", NONNEG, "latent heat of the transformation"),
    rho_e=_f(0.8e-6, "Ohm m", POSITIVE, "NiTi electrical resistivity"),
    h_c=_f(20.0, "W/(m^2 K)", POSITIVE, "convection coefficient, still air"),
    T_amb=_f(20.0, "degC", ANY, "ambient and initial temperature"),
    w_T=_f(2.5, "K", POSITIVE, "width of the transformation"),
    G_M=_f(7.5e9, "Pa", POSITIVE, "effective shear modulus, cold (martensite)"),
    G_A=_f(20e9, "Pa", POSITIVE, "effective shear modulus, hot (austenite)"),
)

# Table 1 springs: NiTiCu (contractor, lift) and NiTi (expander).
_NITICU = dict(d=0.75e-3, D_o=6.5e-3, n_c=21.0, T_tr=65.0)
_NITI = dict(d=2e-3, D_o=11.5e-3, n_c=5.0, T_tr=90.0)


def _element(prefix: str, spring: dict, what: str) -> dict:
    return {
        prefix + "d": _f(spring["d"], "m", POSITIVE, f"{what}: wire diameter"),
        prefix + "D_o": _f(spring["D_o"], "m", POSITIVE, f"{what}: outer coil diameter"),
        prefix + "n_c": _f(spring["n_c"], "", POSITIVE, f"{what}: active coils"),
        prefix + "T_tr": _f(spring["T_tr"], "degC", ANY, f"{what}: transition temperature"),
    }


def _make(name: str, doc: str, fields: dict, prefixes: tuple[str, ...]):
    ns = {"__annotations__": {k: float for k in fields}, "__doc__": doc}
    ns.update(fields)
    ns["_element_prefixes"] = prefixes
    return _register(type(name, (_Params,), ns))


CrawlParams = _make(
    "CrawlParams",
    """Crawl chain parameters (MODEL_SPEC section 2, thermal ones section 4).

    Defaults are the paper's Table 2 where it gives a value. In `thermal` activation the
    stiffnesses come from the coil geometry (E_*, C_*) and G_M, G_A, and the k_* fields
    are unused.
    """,
    dict(
        m=_f(0.2, "kg", POSITIVE, "segment mass (Table 2); scalar or one per segment"),
        mu_off=_f(0.1, "", NONNEG, "friction coefficient, magnet off (Table 2, mu1)"),
        mu_on=_f(1.0, "", NONNEG, "friction coefficient, magnet on (Table 2, mu2)"),
        k_E_cold=_f(0.1, "N/m", NONNEG, "expander stiffness, cold (Table 2, k2)"),
        k_C_cold=_f(0.1, "N/m", NONNEG, "contractor stiffness, cold (Table 2, k1)"),
        k_E_hot=_f(10.0, "N/m", NONNEG, "expander stiffness, hot; to be identified"),
        k_C_hot=_f(10.0, "N/m", NONNEG, "contractor stiffness, hot; to be identified"),
        delta_E=_f(0.10, "m", NONNEG, "expander free stroke (pushes apart)"),
        delta_C=_f(0.0, "m", NONPOS, "contractor free stroke (pulls together)"),
        b=_f(0.001, "N s/m", NONNEG, "link damping (Table 2, b_crawling)"),
        t_phase=_f(1.0, "s", POSITIVE, "gait time unit: duration of one default phase"),
        w=_f(0.02, "s", POSITIVE, "width of the smoothed on/off signals"),
        v_s=_f(1e-3, "m/s", POSITIVE, "velocity scale of the smoothed Coulomb sign"),
        **_THERMAL_SHARED,
        **_element("E_", _NITI, "expander (NiTi)"),
        **_element("C_", _NITICU, "contractor (NiTiCu)"),
    ),
    ("E_", "C_"),
)

_M_LIFT, _R_LIFT = 0.2, 0.77

LiftParams = _make(
    "LiftParams",
    """Lift (rolling) parameters (MODEL_SPEC section 3, thermal ones section 4).

    I defaults to m R^2 (a point mass at R); `lift_params` keeps that relation when m or
    R is changed and I is not.
    """,
    dict(
        m=_f(_M_LIFT, "kg", POSITIVE, "segment mass (Table 2)"),
        R=_f(_R_LIFT, "m", POSITIVE, "radius of curvature (Table 2)"),
        b_r=_f(0.033, "N m s/rad", NONNEG, "rolling damping (Table 2, b_rolling)"),
        I=_f(_M_LIFT * _R_LIFT**2, "kg m^2", POSITIVE, "moment of inertia, m R^2"),
        M_max=_f(1.9, "N m", NONNEG, "lift moment when fully hot; to be identified"),
        k_f=_f(1e3, "N m/rad", NONNEG, "floor stiffness (smoothing)"),
        phi_s=_f(1e-3, "rad", POSITIVE, "floor smoothing angle"),
        c_f=_f(20.0, "N m s/rad", NONNEG, "floor damping (smoothing)"),
        M_mag=_f(0.0, "N m", NONNEG, "return magnet moment, on after the heater"),
        t_heat=_f(10.0, "s", POSITIVE, "heater on from 0 to t_heat"),
        w=_f(0.02, "s", POSITIVE, "width of the smoothed on/off signals"),
        **_THERMAL_SHARED,
        **_element("L_", _NITICU, "lift spring (NiTiCu)"),
    ),
    ("L_",),
)


def lift_params(base: LiftParams | None = None, **values) -> LiftParams:
    """`base` (default LiftParams()) with `values` changed, keeping I = m R^2 when m or R
    changes and I is not given (MODEL_SPEC section 3)."""
    params = (base or LiftParams()).replace(**values)
    if "I" not in values and ("m" in values or "R" in values):
        params = params.replace(I=params.m * params.R**2)
    return params


PRESETS = ("paper", "prototype")


def preset(kind: str, name: str = "paper"):
    """(params, activation) of a named preset for the "crawl" or "lift" model.

    paper:     Table 2 values and the spec's starting values, instant activation.
    prototype: thermal activation with Table 1 geometry; crawl strokes from Table 1,
               delta_E = +0.010 m (the NiTi spring's 10 mm) and delta_C = -0.010 m
               (assumed symmetric) (MODEL_SPEC section 4).
    """
    if kind not in ("crawl", "lift"):
        raise InputError(f"model = {kind!r} is not allowed: choose crawl or lift")
    if name not in PRESETS:
        raise InputError(
            f"preset = {name!r} is not allowed: choose one of {', '.join(PRESETS)}"
            f"{closest(name, PRESETS)}"
        )
    params = CrawlParams() if kind == "crawl" else LiftParams()
    if name == "paper":
        return params, "instant"
    if kind == "crawl":
        params = params.replace(delta_E=0.010, delta_C=-0.010)
    return params, "thermal"
