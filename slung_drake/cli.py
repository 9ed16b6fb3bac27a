"""The ``slung-drake`` command line."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["main"]


def _lqr_demo(args: argparse.Namespace) -> int:
    from slung_drake.lqr_demo import run_lqr_demo

    run_lqr_demo(Path(args.out), r0=args.r0, duration=args.duration)
    return 0


def _positive(text: str) -> float:
    value = float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be > 0, got {text}")
    return value


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="slung-drake", description=__doc__)
    commands = parser.add_subparsers(dest="command", required=True)
    demo = commands.add_parser("lqr-demo", help="LQR damping a displaced load on the "
                                                "prediction plant; table + PNG")
    demo.add_argument("--r0", type=float, default=0.3, help="initial load offset r [m]")
    demo.add_argument("--duration", type=_positive, default=10.0, help="simulated time [s]")
    demo.add_argument("--out", default="runs/lqr-demo", help="output folder")
    demo.set_defaults(func=_lqr_demo)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
