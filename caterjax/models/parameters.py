"""Parameter pytrees: names, units, defaults and allowed ranges declared in one place.

Every model's parameters are a frozen dataclass whose fields are declared statically
(an IDE and a type checker see them) with `param(default, unit, allowed, doc)`, and
registered as a JAX pytree by `parameters`: every field is a leaf (a float or an
array), so any parameter can be traced, differentiated, vmapped or fitted. Static
configuration (number of segments, activation, gait, step) lives in the model, never
here. The thermal constants shared by every SMA element are declared once, in
`ThermalParams`, which a model's parameters inherit.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import numpy as np

from ..errors import InputError, suggest

G_GRAVITY = 9.81  # m/s^2

# Allowed ranges, checked before tracing.
POSITIVE, NONNEG, NONPOS, NEGATIVE, ANY = "> 0", ">= 0", "<= 0", "< 0", "finite"
_BAD = {
    POSITIVE: lambda a: ~(a > 0),
    NONNEG: lambda a: ~(a >= 0),
    NONPOS: lambda a: ~(a <= 0),
    NEGATIVE: lambda a: ~(a < 0),
    ANY: lambda a: np.zeros(a.shape, bool),
}
# the same ranges as traced booleans (True inside), for the run's "params" check
_INSIDE = {
    POSITIVE: lambda a: a > 0,
    NONNEG: lambda a: a >= 0,
    NONPOS: lambda a: a <= 0,
    NEGATIVE: lambda a: a < 0,
    ANY: lambda a: jnp.isfinite(a),
}


def param(
    default: float,
    unit: str,
    allowed: str,
    doc: str,
    per_segment: bool = False,
    scale: float | None = None,
):
    """A parameter field: default (SI units, degC), unit text, allowed range (one of
    POSITIVE, NONNEG, NONPOS, NEGATIVE, ANY; always finite), one-line meaning.
    per_segment: a scalar or one value per segment is allowed. scale: a typical
    magnitude in the parameter's unit, |default| unless given; a parameter whose default
    is 0 declares one, since what is measured relative to a parameter (check-grad's
    central-difference step) needs a scale where its value is 0."""
    if scale is None and default:
        scale = abs(float(default))
    meta = {
        "unit": unit,
        "allowed": allowed,
        "doc": doc,
        "per_segment": per_segment,
        "scale": scale,
    }
    return dataclasses.field(default=default, metadata=meta)


class ParamSet:
    """Behaviour shared by every model's parameter pytree."""

    # coil-element prefixes ("E_", ...) whose D_o must exceed d; set by subclasses
    element_prefixes: tuple[str, ...] = ()

    def __post_init__(self):
        # a list or tuple (CrawlParams(m=[0.2, 0.3])) would be a pytree of numbers, not
        # one array leaf: until 2026-12-24 it failed deep inside the run ('unsupported
        # operand type(s) for /: ... and 'list''), while .replace took it
        for name in self.__dataclass_fields__:
            value = getattr(self, name)
            if isinstance(value, (list, tuple)):
                object.__setattr__(self, name, np.asarray(value))

    @classmethod
    def names(cls) -> tuple[str, ...]:
        """Parameter names, the model's own first, the shared thermal ones last."""
        fields = [f.name for f in dataclasses.fields(cls)]
        shared = set(THERMAL_NAMES)
        return tuple(n for n in fields if n not in shared) + tuple(
            n for n in fields if n in shared
        )

    @classmethod
    def info(cls, name: str) -> dict:
        """Unit, allowed range, meaning, default and scale (a typical magnitude:
        |default|, or the one declared where the default is 0; None if neither) of one
        parameter; `InputError` for an unknown name."""
        if name not in cls.__dataclass_fields__:
            raise InputError(
                f"unknown parameter {name!r} for {cls.__name__}{suggest(name, cls.names())}"
            )
        field = cls.__dataclass_fields__[name]
        return dict(field.metadata, default=field.default)

    @classmethod
    def first_bad(cls, name: str, value) -> float | None:
        """The first of `value` (a number or an array) that parameter `name` does not
        allow (outside its range or not finite); None when it allows every one."""
        arr = np.asarray(value, dtype=float)
        bad = ~np.isfinite(arr) | _BAD[cls.info(name)["allowed"]](np.nan_to_num(arr))
        return float(arr[bad][0]) if np.any(bad) else None

    @classmethod
    def allowed_text(cls, name: str) -> str:
        """What parameter `name` must be, as messages say it: "> 0 (finite) in kg"."""
        info = cls.info(name)
        # "-" is the unit of a pure number (t_phase, a factor): "> 0 (finite) in -"
        # read as a typo
        unit = info["unit"] if info["unit"] not in ("", "-") else ""
        return f"{info['allowed']} (finite){' in ' + unit if unit else ''}"

    def replace(self, **changes):
        """A copy with some parameters changed; unknown names raise `InputError`."""
        for name in changes:
            if name not in self.__dataclass_fields__:
                raise InputError(
                    f"unknown parameter {name!r} for {type(self).__name__}"
                    f"{suggest(name, self.names())}"
                )
        # a list or tuple would be a pytree of numbers, not one array leaf
        changes = {
            k: np.asarray(v) if isinstance(v, (list, tuple)) else v
            for k, v in changes.items()
        }
        return dataclasses.replace(self, **changes)

    def in_range(self):
        """() bool, traced: every parameter finite and inside its allowed range, the
        check `check` makes before tracing, for values it cannot see (inside jit)."""
        # one array per kind of range: a handful of operations, not one per parameter
        # (one per parameter added 0.5-1.1 s to compiling a crawl run, 2.1 s)
        groups: dict[str, list] = {}
        for name, value in self.as_dict().items():
            groups.setdefault(self.info(name)["allowed"], []).append(jnp.ravel(value))
        inside = [
            jnp.all(jnp.isfinite(a) & _INSIDE[kind](a))
            for kind, values in groups.items()
            for a in [jnp.concatenate(values)]
        ]
        return jnp.all(jnp.stack(inside))

    def as_dict(self) -> dict:
        """Parameters by name (leaves as given: floats, numpy or jax arrays)."""
        return {name: getattr(self, name) for name in self.names()}

    def check(self, n_segments: int | None = None) -> None:
        """Raise `InputError` naming the first parameter that is out of range.

        Only concrete values are checked; traced values (inside jit/grad) pass through,
        but for their shape: a per-segment parameter may be a scalar or have shape
        (n_segments,).
        """
        for name in self.names():
            value = getattr(self, name)
            info = self.info(name)
            traced = isinstance(value, jax.core.Tracer)
            try:  # a traced value's shape is known too (a wrong one failed deep inside)
                # text and booleans are no numbers, though float() takes them: until
                # 2026-12-25 replace(k_E_hot="8") ran as 8 N/m and True as 1
                if not traced and np.asarray(value).dtype.kind not in "iuf":
                    raise TypeError
                shape = value.shape if traced else np.asarray(value, dtype=float).shape
            except (TypeError, ValueError):
                raise InputError(
                    f"{name} = {value!r} is not allowed: it must be a number"
                ) from None
            if info["per_segment"] and n_segments and shape not in ((), (n_segments,)):
                raise InputError(
                    f"{name} has shape {shape}; allowed: a scalar or one value per"
                    f" segment, shape ({n_segments},)"
                )
            if traced:
                continue
            arr = np.asarray(value, dtype=float)
            shown = self.first_bad(name, arr)
            if shown is not None:
                raise InputError(
                    f"{name} = {shown!r} is not allowed: it must be"
                    f" {self.allowed_text(name)}"
                )
        self.check_relations()

    def check_relations(self) -> None:
        """Constraints between parameters (a coil's D_o > d; a subclass that adds its
        own calls this one too); InputError if broken. Concrete values only: traced
        ones pass. `check` makes it after the ranges; alone, it checks a value that is
        no design, such as an optimisation's bound at the end of a range (m's lower
        bound 0)."""
        for prefix in self.element_prefixes:
            d, d_o = getattr(self, prefix + "d"), getattr(self, prefix + "D_o")
            traced = isinstance(d_o, jax.core.Tracer) or isinstance(d, jax.core.Tracer)
            if traced:
                continue
            # per-design arrays: name the first pair that fails, not the largest values
            d_o, d = np.broadcast_arrays(np.asarray(d_o, float), np.asarray(d, float))
            bad = d_o <= d
            if np.any(bad):
                i = np.flatnonzero(bad)[0]  # the first such design
                raise InputError(
                    f"{prefix}D_o = {float(d_o.reshape(-1)[i])!r} m is not allowed: the"
                    " outer coil diameter must exceed the wire diameter"
                    f" {prefix}d = {float(d.reshape(-1)[i])!r} m"
                )


def parameters(cls):
    """Class decorator: a frozen dataclass registered as a pytree (all fields leaves)."""
    cls = dataclasses.dataclass(frozen=True)(cls)
    names = [f.name for f in dataclasses.fields(cls)]
    return jax.tree_util.register_dataclass(cls, data_fields=names, meta_fields=[])


@dataclasses.dataclass(frozen=True)
class ThermalParams(ParamSet):
    """Thermal constants shared by every SMA element (lumped Joule-heated coil)."""

    V: float = param(9.0, "V", NONNEG, "supply voltage")
    R_s: float = param(1.5, "Ohm", NONNEG, "supply internal resistance; to be identified")
    rho: float = param(6450.0, "kg/m^3", POSITIVE, "NiTi density")
    c_p: float = param(460.0, "J/(kg K)", POSITIVE, "NiTi specific heat")
    L_lat: float = param(12e3, "J/kg", NONNEG, "latent heat of the transformation")
    rho_e: float = param(0.8e-6, "Ohm m", POSITIVE, "NiTi electrical resistivity")
    h_c: float = param(20.0, "W/(m^2 K)", POSITIVE, "convection coefficient, still air")
    T_amb: float = param(20.0, "degC", ANY, "ambient and initial temperature")
    w_T: float = param(2.5, "K", POSITIVE, "width of the transformation")
    G_M: float = param(7.5e9, "Pa", POSITIVE, "effective shear modulus, cold (martensite)")
    G_A: float = param(20e9, "Pa", POSITIVE, "effective shear modulus, hot (austenite)")


THERMAL_NAMES = tuple(ThermalParams.__annotations__)

# The paper's Table 1 springs: NiTiCu (contractor, lift) and NiTi (expander).
NITICU = dict(d=0.75e-3, D_o=6.5e-3, n_c=21.0, T_tr=65.0)
NITI = dict(d=2e-3, D_o=11.5e-3, n_c=5.0, T_tr=90.0)


def coil_field(spring: dict, key: str, what: str):
    """One coil-geometry field of an element (key: d, D_o, n_c or T_tr)."""
    unit, allowed, doc = {
        "d": ("m", POSITIVE, "wire diameter"),
        "D_o": ("m", POSITIVE, "outer coil diameter"),
        "n_c": ("", POSITIVE, "active coils"),
        "T_tr": ("degC", ANY, "transition temperature"),
    }[key]
    return param(spring[key], unit, allowed, f"{what}: {doc}")


def thermal_only(names, prefixes: tuple[str, ...]) -> set[str]:
    """Names that matter only with thermal activation: shared constants, coil fields."""
    return {n for n in names if n in THERMAL_NAMES or n.startswith(prefixes)}
