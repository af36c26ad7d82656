"""`caterjax check-grad`: reverse vs forward mode vs central differences, per parameter."""

from __future__ import annotations

from ..models import registry
from ..models.protocol import ACTIVATIONS
from .common import prepare_out


def add_parser(sub) -> None:
    grad = sub.add_parser(
        "check-grad", help="reverse vs forward mode vs central differences, per parameter"
    )
    grad.add_argument("--model", choices=("all", *registry.names()), default="all")
    grad.add_argument("--activation", choices=("all", *ACTIVATIONS), default="all")
    grad.add_argument("--out", help="also write DIR/check_grad.json")
    grad.set_defaults(func=run)


def run(args) -> int:
    from ..inference.gradcheck import cases, check, table
    from ..io.files import write_json

    out = prepare_out(args.out) if args.out else None
    chosen = [c for c in cases() if args.model in ("all", c.model.name)]
    chosen = [c for c in chosen if args.activation in ("all", c.model.activation)]
    report, bad = {}, 0
    for case in chosen:
        rows = check(case)
        report[case.name] = rows
        bad += sum(not r["ok"] for r in rows)
        print("\n".join(table(case.name, rows)) + "\n")
    if out is not None:
        write_json(out / "check_grad.json", report)
    n = sum(len(rows) for rows in report.values())
    print(f"{n - bad} of {n} derivatives agree (reverse, forward, central differences)")
    return 1 if bad else 0
