"""Start-up cost of the command line, as whole processes (never run as a timed test).

    python benchmarks/bench_startup.py [--runs N]

Each command is started N times (default 7) as a fresh process with the interpreter this
script runs under; the median and the fastest wall times are printed against the targets of
issue 9. ``-X importtime`` shows where an import spends its time if a figure regresses.
"""

import argparse
import statistics
import subprocess
import sys
import time

COMMANDS = [
    ("cablestation --version", ["-m", "cablestation.cli", "--version"], 0.3),
    ("cablestation equilibrium fig3", ["-m", "cablestation.cli", "equilibrium", "fig3"], 0.6),
    ("python -c 'import cablestation'", ["-c", "import cablestation"], None),
    ("python -c 'import cablestation.cli'", ["-c", "import cablestation.cli"], None),
    ("python -c pass (the interpreter alone)", ["-c", "pass"], None),
]


def wall(args):
    t0 = time.perf_counter()
    subprocess.run([sys.executable, *args], check=True, stdout=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=7, help="processes started per command (default: 7)")
    n = p.parse_args().runs
    print(f"{'command':42s} {'median':>8s} {'fastest':>8s}  target   ({n} runs each, {sys.executable})")
    for label, args, target in COMMANDS:
        wall(args)                                   # warm the file cache
        times = [wall(args) for _ in range(n)]
        med = statistics.median(times)
        verdict = "" if target is None else f"<= {target:.1f} s  {'met' if med <= target else 'NOT MET'}"
        print(f"{label:42s} {med:7.3f}s {min(times):7.3f}s  {verdict}")


if __name__ == "__main__":
    main()
