"""Start-up cost of the command line, as whole processes (never run as a timed test).

    python benchmarks/bench_startup.py [--runs N] [--tree DIR ...]

Each command is started N times (default 9) as a fresh process with the interpreter this
script runs under, and the median and the best wall time and the median CPU time are printed,
the best wall time against the targets of issue 9 (the best of N is what the machine can do;
on a loaded machine the CPU time is the steadier figure), with the load average before and
after. The first run of each command is not counted (it warms the file cache, numba's cache of
the compiled kernel and the unit cache). ``--tree``
(repeatable) times the package found in other checkouts too (put on PYTHONPATH), e.g. a
snapshot of main for a before/after comparison; the runs of all trees are interleaved, so
that a change in the machine's load falls on all of them alike.
``python -X importtime -c "import cablestation.cli"`` shows where an import spends its time.
"""

import argparse
import os
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
RUN_CLI = "import sys; from cablestation.cli import main; sys.exit(main(sys.argv[1:]))"
COMMANDS = [
    ("cablestation --version", ["-c", RUN_CLI, "--version"], 0.3),
    ("cablestation equilibrium fig3", ["-c", RUN_CLI, "equilibrium", "fig3"], 0.6),
    ("cablestation simulate fig3 --scenario case1 --t-end 3000 --dt 0.5",
     ["-c", RUN_CLI, "simulate", "fig3", "--scenario", "case1", "--t-end", "3000", "--dt", "0.5"], 0.7),
    ("python -c 'import cablestation'", ["-c", "import cablestation"], None),
    ("python -c 'import numpy' (a yardstick of the load)", ["-c", "import numpy"], None),
    ("python -c pass (the interpreter alone)", ["-c", "pass"], None),
]


def wall(args, tree):
    """(wall, CPU) seconds of one process; CPU (user + system) depends less on the machine's load."""
    env = {**os.environ, "PYTHONPATH": str(tree)}
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t0 = time.perf_counter()
    # cwd: with -c the current folder comes first on sys.path, before PYTHONPATH
    subprocess.run([sys.executable, *args], check=True, stdout=subprocess.DEVNULL, env=env, cwd=tempfile.gettempdir())
    t = time.perf_counter() - t0
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    return t, (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=9, help="processes started per command and tree (default: 9)")
    p.add_argument("--tree", action="append", default=[], type=Path,
                   help="another checkout to time beside this one (repeatable)")
    opts = p.parse_args()
    trees = [ROOT, *[t.resolve() for t in opts.tree]]
    print(f"start-up of whole processes, {opts.runs} runs each: median wall [best wall] (median CPU); "
          f"{sys.executable}; load average {os.getloadavg()[0]:.2f}")
    print(f"{'command':40s}" + "".join(f"{t.name:>30s}" for t in trees) + "   target (best wall)")
    for label, args, target in COMMANDS:
        for tree in trees:
            wall(args, tree)                          # warm the file cache
        times = {tree: [] for tree in trees}
        for _ in range(opts.runs):
            for tree in trees:
                times[tree].append(wall(args, tree))
        med = {t: (statistics.median(w for w, _ in times[t]), min(w for w, _ in times[t]),
                   statistics.median(c for _, c in times[t])) for t in trees}
        cells = "".join(f"{med[t][0]:11.3f}s [{med[t][1]:.3f}s] ({med[t][2]:.3f}s)" for t in trees)
        verdict = ""
        if target is not None:
            met = med[ROOT][1] <= target
            verdict = f"   <= {target:.1f} s: {'met' if met else 'NOT MET'} (this tree)"
        if len(label) > 40:
            print(label)
            label = ""
        print(f"{label:40s}{cells}{verdict}")
    print(f"load average at the end: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
