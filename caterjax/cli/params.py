"""`caterjax params [MODEL]`: every parameter of a model with unit, default and range."""

from __future__ import annotations

from ..models import registry


def add_parser(sub) -> None:
    p = sub.add_parser("params", help="list a model's parameters (unit, default, range)")
    p.add_argument("model", nargs="?", choices=registry.names(), help="default: all")
    p.set_defaults(func=run)


def lines(model_name: str) -> list[str]:
    """The parameter table of one registered model, as text lines."""
    cls = registry.get(model_name)
    presets = ", ".join(f"{k} ({v[1]})" for k, v in cls.presets().items())
    out = [
        f"{cls.name}: {cls.description}",
        f"  static options: {', '.join(cls.options) or 'none'}; presets: {presets}",
        f"  {'name':<10s} {'unit':<10s} {'default':>11s}  {'allowed':<8s} meaning",
    ]
    thermal = cls.inert_parameters("instant")
    instant = cls.inert_parameters("thermal")
    for name in cls.params_type.names():
        info = cls.params_type.info(name)
        note = " [thermal only]" if name in thermal else ""
        note = " [instant only]" if name in instant else note
        note = " [unused]" if name in thermal and name in instant else note
        out.append(
            f"  {name:<10s} {info['unit'] or '-':<10s} {info['default']:>11.5g}"
            f"  {info['allowed']:<8s} {info['doc']}{note}"
        )
    return out


def run(args) -> int:
    chosen = [args.model] if args.model else list(registry.names())
    for k, name in enumerate(chosen):
        if k:
            print()
        print("\n".join(lines(name)))
    print("\nUnits are SI (temperatures in degC); the equations are in docs/model.md.")
    return 0
