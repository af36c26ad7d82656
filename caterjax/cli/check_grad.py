"""`caterjax check-grad`: reverse vs forward mode vs central differences, per parameter."""

from __future__ import annotations

import sys

from ..models import registry
from ..models.protocol import ACTIVATIONS
from .common import prepare_out


def add_parser(sub) -> None:
    grad = sub.add_parser(
        "check-grad", help="reverse vs forward mode vs central differences, per parameter"
    )
    # (until 2026-12-25 --help listed these two bare, the only options without a help)
    grad.add_argument(
        "--model",
        choices=("all", *registry.names()),
        default="all",
        help="the model whose parameters to check (default: all)",
    )
    grad.add_argument(
        "--activation",
        choices=("all", *ACTIVATIONS),
        default="all",
        help="the activation to check (default: all)",
    )
    grad.add_argument("--out", help="also write DIR/check_grad.json")
    grad.set_defaults(func=run)


def run(args) -> int:
    from ..inference.gradcheck import cases, check, metric_text, table
    from ..io.files import write_json

    out = prepare_out(args.out) if args.out else None
    chosen = [c for c in cases() if args.model in ("all", c.model.name)]
    chosen = [c for c in chosen if args.activation in ("all", c.model.activation)]
    report, metrics, bad = {}, {}, 0
    for k, case in enumerate(chosen, 1):
        # a case compiles and runs for up to a minute or more (4.6 min for all six
        # cold): say which, on stderr, as the other long commands do (until 2026-12-25
        # nothing showed until its table)
        print(f"check-grad: case {k}/{len(chosen)}: {case.name} ...", file=sys.stderr)
        rows = check(case)
        report[case.name] = rows
        bad += sum(not r["ok"] for r in rows)
        metrics[case.name] = metric_text(case)
        print("\n".join(table(f"{case.name}, d/dp of {metrics[case.name]}", rows)) + "\n")
    if out is not None:
        write_json(out / "check_grad.json", {**report, "metrics": metrics})
    n = sum(len(rows) for rows in report.values())
    noisy = sum(r["ok"] and r["below_fd_noise"] for rows in report.values() for r in rows)
    print(
        f"{n - bad} of {n} derivatives agree (reverse, forward, central differences);"
        f" {noisy} of them {'is' if noisy == 1 else 'are'} below the central"
        " differences' rounding noise, where reverse and forward agree and the"
        f" differences cannot confirm {'it' if noisy == 1 else 'them'}"
    )
    return 1 if bad else 0
