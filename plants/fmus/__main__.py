"""``python -m plants.fmus build NAME [--out FILE]``: build one of the project's FMUs."""

from __future__ import annotations

import argparse
import sys

from plants.fmus import MODELS, build


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m plants.fmus", description="Build the project's FMUs "
                                     "(FMI 2.0 co-simulation, compiled for this platform with FMPy's tools).")
    sub = parser.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="build one FMU")
    b.add_argument("name", choices=sorted(MODELS))
    b.add_argument("--out", help="the FMU file to write (default: NAME.fmu)")
    b.add_argument("--fmi", type=int, choices=(2, 3), default=2, help="the FMI version (default 2)")
    args = parser.parse_args(argv)
    try:
        path = build(args.name, args.out or f"{args.name}.fmu", args.fmi)
    except RuntimeError as err:
        print(f"error: {err}", file=sys.stderr)
        return 1
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
