"""Build CableStation.fmu for a case: ``python build_fmu.py [CASE] [-o FILE.fmu] [--scenario NAME]
[--with-reference]``; the same as ``cablestation build-fmu`` (see ``--help``)."""

import sys

from cablestation.cli import main

if __name__ == "__main__":
    sys.exit(main(["build-fmu", *sys.argv[1:]]))
