"""The `usmforce` command line."""
from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _cmd_build(args) -> int:
    from .build import build
    from .ssp import build_archive
    dest = Path(args.dest)
    for path in build(dest, args.only or None):
        print(f"built {path}")
    print(f"built {build_archive(dest)}")
    return 0


def _cmd_validate(args) -> int:
    from .fmutools import validate_all
    return validate_all([Path(p) for p in args.fmus] or None)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="usmforce", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("build", help="build every FMU into fmus/")
    p.add_argument("--dest", default=str(Path(__file__).resolve().parent.parent / "fmus"))
    p.add_argument("--only", nargs="*", help="model names to build (default: all)")
    p.set_defaults(func=_cmd_build)
    p = sub.add_parser("validate", help="run fmpy's validation on every built FMU; non-zero exit on any problem")
    p.add_argument("fmus", nargs="*", help="FMU files (default: fmus/*.fmu)")
    p.set_defaults(func=_cmd_validate)
    args = parser.parse_args(argv)
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
