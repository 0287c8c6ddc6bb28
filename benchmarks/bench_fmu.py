"""FMU benchmark: Case I in a minimal C host and in fmpy, on the compiled path and on the numpy
path (CABLESTATION_NUMBA=0), beside the library's free run, all measured in this one run.

    python benchmarks/bench_fmu.py

The C host (benchmarks/fmu_host.c, compiled here with the system's cc) is what a C/C++
simulator pays for the FMU: it loads the FMU's binary once and runs whole simulations
(fmi2Instantiate to fmi2FreeInstance), each communication step an fmi2DoStep and one
fmi2GetReal of six outputs. fmpy.simulate_fmu adds its own Python work per step (tens of us),
which is not the FMU's; both are shown.

Prints, for each path:
- 300 s at 0.1 s communication steps: the FMU against the library's free run on the same grid
  (target: FMU / library <= 1.5);
- 30 s at 1 ms communication steps against the same 30 s at 0.1 s steps (target <= 10);
- the C host's cost of one 1 ms step, split into fmi2DoStep and fmi2GetReal of the outputs,
  beside a call that the slave answers in Python (fmi2GetReal of a parameter);
- the FMU's accuracy (C host) and the library's against a tight reference (the library at
  rtol 1e-13), largest error relative to each signal's size.
Each time is the best of a few repeats; the load average is printed (the machine is shared).
"""

import os
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

import numpy as np
from fmpy import read_model_description, simulate_fmu

from cablestation import equilibrium as eqm
from cablestation import responses
from cablestation.caseio import load_case
from cablestation.fmu import NATIVE_LIBRARY, build

OUTPUTS = ["q[1]", "q[2]", "q[4]", "q[7]", "separation", "tension[1]"]
RTOL = 1e-10
HOST_SOURCE = Path(__file__).with_name("fmu_host.c")
PATHS = {"compiled": "1", "numpy": "0"}          # CABLESTATION_NUMBA


def best_of(f, n=3):
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        result = f()
        times.append(time.perf_counter() - t0)
    return min(times), result


class CHost:
    """benchmarks/fmu_host.c, compiled, on the FMU extracted to ``folder``."""

    def __init__(self, fmu, folder):
        cc = shutil.which(os.environ.get("CC") or "cc")
        if cc is None:
            raise SystemExit("bench_fmu: no C compiler (cc) to build benchmarks/fmu_host.c")
        self.exe = Path(folder) / "fmu_host"
        subprocess.run([cc, "-O2", "-o", str(self.exe), str(HOST_SOURCE), "-ldl"], check=True)
        unzipped = Path(folder) / "fmu"
        zipfile.ZipFile(fmu).extractall(unzipped)
        md = read_model_description(str(fmu))
        vr = {v.name: v.valueReference for v in md.modelVariables}
        self.args = [str(unzipped / NATIVE_LIBRARY), md.guid, (unzipped / "resources").as_uri()]
        self.vrs = [str(vr["spin_rate"])] + [str(vr[n]) for n in OUTPUTS]
        self.out = Path(folder) / "out.bin"

    def run(self, stop, step, numba, repeats=3):
        """Best whole run and best loop [s], the parts of a step [s], and the first run's outputs."""
        env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin"), "CABLESTATION_NUMBA": numba}
        proc = subprocess.run([str(self.exe), *self.args, repr(stop), repr(step), str(repeats), str(self.out),
                               *self.vrs], capture_output=True, text=True, env=env, timeout=3600)
        if proc.returncode != 0:
            raise SystemExit(f"bench_fmu: the C host failed (exit {proc.returncode}):\n{proc.stderr}")
        runs = np.array([[float(x) for x in ln.split()[1:]] for ln in proc.stdout.splitlines()
                         if ln.startswith("run ")])
        parts = {ln.split()[0]: float(ln.split()[1]) for ln in proc.stdout.splitlines() if not ln.startswith("run ")}
        rows = np.fromfile(self.out).reshape(-1, len(OUTPUTS) + 1)
        cols = {"time": rows[:, 0]} | {n: rows[:, i + 1] for i, n in enumerate(OUTPUTS)}
        return runs[:, 0].min(), runs[:, 2].min(), parts, cols


def with_path(numba, f):
    """f() with CABLESTATION_NUMBA=numba in this process (the FMU's slave in fmpy reads it too)."""
    old = os.environ.get("CABLESTATION_NUMBA")
    os.environ["CABLESTATION_NUMBA"] = numba
    try:
        return f()
    finally:
        if old is None:
            del os.environ["CABLESTATION_NUMBA"]
        else:
            os.environ["CABLESTATION_NUMBA"] = old


def fmpy_run(path, stop, step):
    return simulate_fmu(str(path), stop_time=stop, step_size=step, output_interval=step, output=OUTPUTS,
                        relative_tolerance=RTOL)


def columns(r):
    """A library response as the FMU's OUTPUTS."""
    return {"q[1]": r.q[:, 0], "q[2]": r.q[:, 1], "q[4]": r.q[:, 3], "q[7]": r.q[:, 6], "separation": r.separation,
            "tension[1]": r.tensions[:, 0]}


def error(cols, ref, R_e):
    """Largest deviation from the reference over OUTPUTS, relative to each signal's size (the
    separation's excursion from R_e)."""
    return max(np.abs(cols[n] - ref[n]).max() / np.abs(ref[n] - (R_e if n == "separation" else 0.0)).max()
               for n in OUTPUTS)


def measure(host, path, case, e, q0, qdot0, numba):
    grid = responses.time_grid(300.0, 0.1)
    m = {}
    n = 7 if numba == "1" else 3                                        # repeats: cheap on the compiled path
    m["c300"], m["c300_loop"], _, m["cols300"] = host.run(300.0, 0.1, numba, n)
    m["c30"], m["c30_loop"], _, _ = host.run(30.0, 0.1, numba, n)
    m["c30f"], m["c30f_loop"], m["parts"], m["cols_fine"] = host.run(30.0, 1e-3, numba, n - 1)
    with_path(numba, lambda: fmpy_run(path, 0.1, 0.1))                   # imports, first instantiation
    m["f300"], _ = with_path(numba, lambda: best_of(lambda: fmpy_run(path, 300.0, 0.1)))
    m["f30"], _ = with_path(numba, lambda: best_of(lambda: fmpy_run(path, 30.0, 0.1)))
    m["f30f"], _ = with_path(numba, lambda: best_of(lambda: fmpy_run(path, 30.0, 1e-3), n=2))
    m["lib"], m["lib300"] = with_path(numba, lambda: best_of(
        lambda: responses.simulate_nonlinear(case, e, q0, qdot0, grid, rtol=RTOL)))
    return m


def main():
    case = load_case("fig3")
    e = eqm.solve(case)
    q0, qdot0 = responses.initial_q(e, case.scenario("case1"))
    load0 = os.getloadavg()
    with tempfile.TemporaryDirectory() as tmp:
        path = build(case, Path(tmp) / "CableStation.fmu", scenario="case1", rtol=RTOL)
        host = CHost(path, tmp)
        host.run(0.1, 0.1, "1", repeats=1)                            # numba's cache, warm
        results = {name: measure(host, path, case, e, q0, qdot0, numba) for name, numba in PATHS.items()}
    load1 = os.getloadavg()
    grid = responses.time_grid(300.0, 0.1)
    tight = columns(responses.simulate_nonlinear(case, e, q0, qdot0, grid, rtol=1e-13))
    fine_t = results["compiled"]["cols_fine"]["time"]
    tight_fine = columns(responses.simulate_nonlinear(case, e, q0, qdot0, fine_t, rtol=1e-13))
    R_e = e.separation

    def row(label, f, fmt="{:.4f} s"):
        print(f"  {label:<52}" + "".join(f"{fmt.format(f(results[p])):>18}" for p in PATHS))

    print(f"CableStation FMU, Case I, rtol {RTOL}, Python {sys.version.split()[0]}; load average "
          f"{load0[0]:.2f} at the start, {load1[0]:.2f} at the end (2 cores, shared)")
    print(f"  {'':<52}" + "".join(f"{p + ' path':>18}" for p in PATHS))
    print("300 s at 0.1 s communication steps")
    row("C host, whole run (instantiate to free)", lambda m: m["c300"])
    row("C host, the doStep + getReal loop", lambda m: m["c300_loop"])
    row("fmpy.simulate_fmu", lambda m: m["f300"])
    row("library free run (simulate_nonlinear)", lambda m: m["lib"])
    row("FMU / library, C host whole run (target <= 1.5)", lambda m: m["c300"] / m["lib"], "{:.2f}")
    row("FMU / library, C host loop", lambda m: m["c300_loop"] / m["lib"], "{:.2f}")
    row("FMU / library, fmpy", lambda m: m["f300"] / m["lib"], "{:.2f}")
    print("30 s at 1 ms against 30 s at 0.1 s communication steps")
    row("C host, whole run: at 1 ms", lambda m: m["c30f"])
    row("C host, whole run: at 0.1 s", lambda m: m["c30"])
    row("C host, whole run: ratio (target <= 10)", lambda m: m["c30f"] / m["c30"], "{:.1f}")
    row("C host, loop: at 1 ms", lambda m: m["c30f_loop"])
    row("C host, loop: at 0.1 s", lambda m: m["c30_loop"])
    row("C host, loop: ratio", lambda m: m["c30f_loop"] / m["c30_loop"], "{:.1f}")
    row("fmpy: at 1 ms", lambda m: m["f30f"])
    row("fmpy: at 0.1 s", lambda m: m["f30"])
    row("fmpy: ratio", lambda m: m["f30f"] / m["f30"], "{:.1f}")
    print("one 1 ms communication step in the C host")
    row("fmi2DoStep", lambda m: m["parts"]["dostep"] * 1e6, "{:.2f} us")
    row(f"fmi2GetReal of {len(OUTPUTS)} outputs (after a doStep: buffer)", lambda m: m["parts"]["getreal"] * 1e6,
        "{:.3f} us")
    row("fmi2GetReal of a parameter (answered in Python)", lambda m: m["parts"]["parameter"] * 1e6, "{:.2f} us")
    print("accuracy against the library at rtol 1e-13 (largest error relative to each signal's size)")
    row("FMU (C host), 300 s at 0.1 s", lambda m: error(m["cols300"], tight, R_e), "{:.2e}")
    row("library free run, 300 s at 0.1 s", lambda m: error(columns(m["lib300"]), tight, R_e), "{:.2e}")
    row("FMU (C host), 30 s at 1 ms", lambda m: error(m["cols_fine"], tight_fine, R_e), "{:.2e}")


if __name__ == "__main__":
    main()
