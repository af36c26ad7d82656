"""The fixed-step schemes by name (recipes, specs and the command line name them), the
default, and the check that a scheme can run a model."""

from __future__ import annotations

from ..errors import InputError, closest
from .ars222 import ARS222
from .exact_flow import ExactFlow
from .imex_euler import IMEXEuler

# schemes by name, for recipes and specs; the default
SCHEMES = {"ars222": ARS222(), "imex_euler": IMEXEuler(), "exact_flow": ExactFlow()}
DEFAULT_SCHEME = SCHEMES["ars222"]


def scheme_named(field: str, name: str, model=None):
    """SCHEMES[name], or InputError naming `field` unless name is a scheme (that can run
    `model`, when given)."""
    scheme = SCHEMES.get(name)
    if scheme is None:
        raise InputError(
            f"{field} = {name!r} is not allowed: choose one of {', '.join(SCHEMES)}"
            f"{closest(str(name), SCHEMES)}"
        )
    if model is not None:
        try:
            check_scheme(model, scheme)
        except InputError as err:
            raise InputError(str(err).replace("scheme = ", f"{field} = ", 1)) from None
    return scheme


def check_scheme(model, scheme):
    """scheme (None: the default; a name: SCHEMES[name]), or InputError if it is no
    scheme or cannot run `model`."""
    if isinstance(scheme, str):
        return scheme_named("scheme", scheme, model)
    if isinstance(scheme, type) or not callable(
        getattr(scheme or DEFAULT_SCHEME, "step", None)
    ):
        kind = "a class" if isinstance(scheme, type) else f"a {type(scheme).__name__}"
        raise InputError(
            f"scheme = {scheme!r} is {kind}; allowed: None, a name ({', '.join(SCHEMES)})"
            " or an instance such as caterjax.ExactFlow()"
        )
    scheme = scheme or DEFAULT_SCHEME
    why = scheme.unsupported(model)
    if why is not None:
        allowed = [n for n, s in SCHEMES.items() if s.unsupported(model) is None]
        raise InputError(
            f"scheme = {scheme.name!r} is not allowed for this model: {why}; choose one"
            f" of {', '.join(allowed)}"
        )
    return scheme
