"""Build CableStation.fmu for a case: ``python build_fmu.py [CASE] [-o FILE.fmu] [--with-reference]``."""

import argparse
import sys

from cablestation.errors import CablestationError
from cablestation.fmu import build


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("case", nargs="?", default="fig3", help="bundled case name or TOML path (default: fig3)")
    p.add_argument("-o", "--out", default="dist/CableStation.fmu", help="output FMU path")
    p.add_argument("--scenario", default="default",
                   help="scenario giving the start values of dq0, dqdot0 (default: the case's first)")
    p.add_argument("--with-reference", action="store_true",
                   help="also write <Model>_ref.csv, _in.csv, _ref.opt and ReadMe.txt (FMI cross-check layout)")
    args = p.parse_args(argv)
    try:
        path = build(args.case, args.out, scenario=args.scenario, with_reference=args.with_reference)
    except CablestationError as exc:
        print(f"build_fmu: error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {path}" + (" and its reference files beside it" if args.with_reference else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
