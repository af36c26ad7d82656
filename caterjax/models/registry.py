"""The one map from a model's name to its class, and building a run from names.

Everything above the models (command line, recipes, sweep specs, trace loading,
check-grad) looks models up here: adding a model is one module plus one `register`
line in `caterjax/models/__init__.py`.
"""

from __future__ import annotations

from ..errors import InputError, closest, suggest
from .protocol import Model, check_activation, check_used

_MODELS: dict[str, type[Model]] = {}


def register(cls: type[Model]) -> type[Model]:
    """Add a model class under `cls.name` (also usable as a class decorator)."""
    if not (isinstance(cls, type) and issubclass(cls, Model)):
        raise TypeError(f"{cls!r} does not implement caterjax.models.Model")
    held = _MODELS.get(cls.name)
    if held is not None and held is not cls:  # a subclass that kept its parent's name
        raise InputError(
            f"model name {cls.name!r} is registered already (by {held.__qualname__});"
            f" allowed: a new name (the class's `name`), or unregister({cls.name!r})"
            " first to replace it"
        )
    _MODELS[cls.name] = cls
    return cls


def names() -> tuple[str, ...]:
    """Registered model names, in registration order."""
    return tuple(_MODELS)


def get(name: str, field: str = "model") -> type[Model]:
    """The model class registered as `name`; InputError naming `field` otherwise."""
    if name not in _MODELS:
        raise InputError(
            f"{field} = {name!r} is not allowed: choose one of {', '.join(_MODELS)}"
            f"{closest(str(name), _MODELS)}"
        )
    return _MODELS[name]


def parameter_hint(name: str, model: type[Model]) -> str:
    """What to tell a user who typed a parameter name `model` does not have: which
    other model has it ("k_E_hot is a parameter of the crawl model"), else a close
    name, else where the list is."""
    option_of = [m for m, cls in _MODELS.items() if name in cls.options]
    if option_of:
        return f"; {name} is a static option of {' and '.join(option_of)} only"
    owners = [m for m, cls in _MODELS.items() if name in cls.params_type.names()]
    if owners:
        return (
            f"; {name} is a parameter of the {' and '.join(owners)} model"
            f"{'s' if len(owners) > 1 else ''}, not of {model.name}"
        )
    names = model.params_type.names()
    near = suggest(name, names)
    return near or f" (`caterjax params {model.name}` lists them)"


def unknown_parameter(name: str, model: type[Model], where: str) -> InputError:
    """The error for a parameter name that `model` does not have, typed in `where`."""
    if name in model.options:
        return InputError(
            f"{name} in {where} is not allowed: it is a static option of {model.name},"
            " not a parameter"
        )
    option_of = [m for m, cls in _MODELS.items() if name in cls.options]
    if option_of:
        return InputError(
            f"{name} in {where} is not allowed for {model.name}: it is a static option"
            f" of {' and '.join(option_of)} only"
        )
    return InputError(f"unknown parameter {name!r} in {where}{parameter_hint(name, model)}")


def preset(model: type[Model] | str, name: str | None = None, field: str = "preset"):
    """(params, activation) of a named preset of `model` (a class or a registered
    name; preset None: its first); InputError naming `field` for an unknown one."""
    if isinstance(model, str):
        model = get(model)
    presets = model.presets()
    if name is None:
        name = next(iter(presets))
    if name not in presets:
        raise InputError(
            f"{field} = {name!r} is not allowed: choose one of {', '.join(presets)}"
            f"{closest(str(name), presets)}"
        )
    return presets[name]


def build(
    name: str,
    *,
    preset_name: str | None = None,
    activation: str | None = None,
    options: dict | None = None,
    values: dict | None = None,
    where: str = "--set",
):
    """(model, params) from names: the model, a preset, an activation (default the
    preset's), static options (e.g. n_segments) and parameter values by name.

    Every name and value is checked before anything is traced; errors name the field.
    """
    cls = get(name)
    params, preset_activation = preset(cls, preset_name)
    options = dict(options or {})
    for key in options:
        if key not in cls.options:
            allowed = ", ".join(cls.options) or "none"
            raise InputError(
                f"{key} is not allowed for {cls.name}; its static options: {allowed}"
            )
    values = dict(values or {})
    for key in values:
        if key not in cls.params_type.names():
            raise unknown_parameter(key, cls, where)
    model = cls.from_options(check_activation(activation or preset_activation), **options)
    # a value the run ignores is refused as such before its relations are checked (an
    # instant crawl's --set E_d=0.02 was refused for its coil, E_D_o > E_d)
    check_used(values, model, f"{where} ")
    params = cls.with_values(params, values)
    params.check(model.n_segments)
    return model, params


def unregister(name: str) -> None:
    """Remove a registered model (for tests that register a temporary one)."""
    _MODELS.pop(name, None)
