"""Consecutive runs of the FMU in each real host, with nothing but the venv on PATH:

    python tests/stress_hosts.py [RUNS] [STOP_TIME]      (defaults: 100 runs of 5 s)

fmuCheck, the OMSimulator command line and fmpy (a fresh Python process each run) run the
fig3 FMU RUNS times each; every run must exit 0 and give fmpy's first result (to 1e-12 of
each signal's size; bit for bit between fmpy runs). Prints the exit codes per host and the
time taken; exits 1 if any run failed. The default test run does 20 of each
(tests/test_fmu_hosts.py); this is the 100-run figure of issue 8.
"""

import collections
import sys
import tempfile
import time
from pathlib import Path

import hosts
import numpy as np

from cablestation.fmu import build

OUTPUTS = [f"q[{i}]" for i in range(1, 10)] + ["separation", "tension[1]", "omega1[3]", "energy"]


def deviation(cols, reference):
    """Largest |host - fmpy| over the outputs, relative to each signal's size, at the host's times."""
    idx = [int(np.argmin(np.abs(reference["time"] - t))) for t in cols["time"]]
    if not np.allclose(reference["time"][idx], cols["time"], atol=1e-9):
        return np.inf
    return max(float(np.abs(cols[n] - reference[n][idx]).max() / max(np.abs(reference[n][idx]).max(), 1e-300))
               for n in OUTPUTS)


def main(runs=100, stop=5.0):
    failures = 0
    with tempfile.TemporaryDirectory(prefix="cs_stress_") as tmp:
        tmp = Path(tmp)
        fmu = build("fig3", tmp / "CableStation.fmu")
        proc, reference = hosts.fmpy_simulate(fmu, stop, OUTPUTS)
        if reference is None:
            print(f"fmpy reference run failed: {hosts.describe(proc)}", file=sys.stderr)
            return 1
        oms = hosts.unpack_omsimulator(tmp / "oms")

        def fmucheck():
            proc, log, out = hosts.fmucheck(fmu, tmp, stop=stop)
            ok = proc.returncode == 0 and "Simulation finished successfully" in log
            return proc, deviation(hosts.read_csv(out), reference) if ok else np.inf

        def omsimulator():
            (tmp / "out.mat").unlink(missing_ok=True)
            proc = hosts.omsimulator(oms, [fmu, "--mode=cs", f"--stopTime={stop}", "--stepSize=0.1",
                                           "--resultFile=out.mat"], tmp)
            ok = proc.returncode == 0 and (tmp / "out.mat").exists()
            return proc, deviation(hosts.read_oms_mat(tmp / "out.mat"), reference) if ok else np.inf

        def fmpy():
            proc, cols = hosts.fmpy_simulate(fmu, stop, OUTPUTS)
            same = cols is not None and all(np.array_equal(cols[n], reference[n]) for n in ["time", *OUTPUTS])
            return proc, 0.0 if same else np.inf

        runners = {"fmuCheck": fmucheck if hosts.FMUCHECK.is_file() else None,
                   "OMSimulator": omsimulator if oms else None, "fmpy": fmpy}
        print(f"{runs} consecutive runs of {stop} s per host; environment: {hosts.clean_env()}")
        for name, runner in runners.items():
            if runner is None:
                print(f"  {name:12s} skipped: not found under {hosts.TOOLS}")
                continue
            codes, worst, t0 = collections.Counter(), 0.0, time.perf_counter()
            for k in range(runs):
                proc, dev = runner()
                codes[proc.returncode] += 1
                worst = max(worst, dev)
                if proc.returncode != 0 or not dev <= 1e-12:
                    failures += 1
                    print(f"  {name} run {k}: deviation {dev:.3g}, {hosts.describe(proc)}", file=sys.stderr)
            print(f"  {name:12s} exit codes {dict(codes)}; largest deviation from fmpy {worst:.2g}; "
                  f"{time.perf_counter() - t0:.1f} s")
    return 1 if failures else 0


if __name__ == "__main__":
    argv = sys.argv[1:]
    sys.exit(main(int(argv[0]) if argv else 100, float(argv[1]) if len(argv) > 1 else 5.0))
