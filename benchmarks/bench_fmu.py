"""FMU benchmark: Case I in a minimal C host and in fmpy, for the native FMU and the Python-slave
FMU (the fallback, on its compiled path), beside the library's compiled free run, all measured
side by side in this one run.

    python benchmarks/bench_fmu.py

The C host (benchmarks/fmu_host.c, compiled here with the system's cc) is what a C/C++
simulator pays for the FMU: it loads the FMU's binary once and runs whole simulations
(fmi2Instantiate to fmi2FreeInstance), each communication step an fmi2DoStep and one
fmi2GetReal of six outputs. fmpy.simulate_fmu adds its own Python work per step (tens of us),
which is not the FMU's; both are shown.

Prints, for each FMU:
- instantiate to the end of initialisation, fig3 (target for the native FMU: <= 5 ms);
- one 1 ms communication step (target <= 0.5 us), split into fmi2DoStep and fmi2GetReal;
- 300 s at 0.1 s communication steps in the C host against the library's compiled free run on
  the same grid (target <= 1.2);
- 30 s at 1 ms against 30 s at 0.1 s communication steps;
- the FMU file's size (target <= 2 MB);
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
from cablestation.fmu import build

OUTPUTS = ["q[1]", "q[2]", "q[4]", "q[7]", "separation", "tension[1]"]
RTOL = 1e-10
HOST_SOURCE = Path(__file__).with_name("fmu_host.c")
ENGINES = ("native", "python")
NATIVE_LIBRARY = "binaries/linux64/CableStation.so"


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

    def run(self, stop, step, repeats=3):
        """Best whole run, best initialisation and best loop [s], the parts of a step [s], and the
        first run's outputs."""
        env = {"PATH": os.environ.get("PATH", "/usr/bin:/bin")}
        proc = subprocess.run([str(self.exe), *self.args, repr(stop), repr(step), str(repeats), str(self.out),
                               *self.vrs], capture_output=True, text=True, env=env, timeout=3600)
        if proc.returncode != 0:
            raise SystemExit(f"bench_fmu: the C host failed (exit {proc.returncode}):\n{proc.stderr}")
        runs = np.array([[float(x) for x in ln.split()[1:]] for ln in proc.stdout.splitlines()
                         if ln.startswith("run ")])
        parts = {ln.split()[0]: float(ln.split()[1]) for ln in proc.stdout.splitlines() if not ln.startswith("run ")}
        rows = np.fromfile(self.out).reshape(-1, len(OUTPUTS) + 1)
        cols = {"time": rows[:, 0]} | {n: rows[:, i + 1] for i, n in enumerate(OUTPUTS)}
        return runs[:, 0].min(), runs[:, 1].min(), runs[:, 2].min(), parts, cols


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


def measure(host, path, case, e, q0, qdot0):
    m = {}
    m["c300"], m["init"], m["c300_loop"], _, m["cols300"] = host.run(300.0, 0.1, 7)
    m["c30"], _, m["c30_loop"], _, _ = host.run(30.0, 0.1, 7)
    m["c30f"], _, m["c30f_loop"], m["parts"], m["cols_fine"] = host.run(30.0, 1e-3, 5)
    fmpy_run(path, 0.1, 0.1)                                           # imports, first instantiation
    m["f300"], _ = best_of(lambda: fmpy_run(path, 300.0, 0.1))
    m["f30f"], _ = best_of(lambda: fmpy_run(path, 30.0, 1e-3), n=2)
    m["size"] = Path(path).stat().st_size
    return m


def main():
    case = load_case("fig3")
    e = eqm.solve(case)
    q0, qdot0 = responses.initial_q(e, case.scenario("case1"))
    grid = responses.time_grid(300.0, 0.1)
    load0 = os.getloadavg()
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for engine in ENGINES:
            folder = Path(tmp) / engine
            folder.mkdir()
            path = build(case, folder / "CableStation.fmu", scenario="case1", rtol=RTOL, engine=engine)
            host = CHost(path, folder)
            host.run(0.1, 0.1, repeats=1)                                  # caches warm
            results[engine] = measure(host, path, case, e, q0, qdot0)
        responses.simulate_nonlinear(case, e, q0, qdot0, grid[:10], rtol=RTOL)      # the compiled path, warm
        lib, lib300 = best_of(lambda: responses.simulate_nonlinear(case, e, q0, qdot0, grid, rtol=RTOL), n=7)
    load1 = os.getloadavg()
    tight = columns(responses.simulate_nonlinear(case, e, q0, qdot0, grid, rtol=1e-13))
    fine_t = results["native"]["cols_fine"]["time"]
    tight_fine = columns(responses.simulate_nonlinear(case, e, q0, qdot0, fine_t, rtol=1e-13))
    R_e = e.separation

    def row(label, f, fmt="{:.4f} s"):
        print(f"  {label:<56}" + "".join(f"{fmt.format(f(results[p])):>18}" for p in ENGINES))

    print(f"CableStation FMU, Case I, rtol {RTOL}, Python {sys.version.split()[0]}; load average "
          f"{load0[0]:.2f} at the start, {load1[0]:.2f} at the end (2 cores, shared)")
    print(f"  {'':<56}" + "".join(f"{p + ' FMU':>18}" for p in ENGINES))
    row("instantiate to end of initialisation (native target <= 5 ms)", lambda m: m["init"] * 1e3, "{:.3f} ms")
    print("one 1 ms communication step in the C host")
    row("fmi2DoStep (target <= 0.5 us)", lambda m: m["parts"]["dostep"] * 1e6, "{:.3f} us")
    row(f"fmi2GetReal of {len(OUTPUTS)} outputs after a doStep", lambda m: m["parts"]["getreal"] * 1e6, "{:.3f} us")
    row("fmi2GetReal of a parameter", lambda m: m["parts"]["parameter"] * 1e6, "{:.3f} us")
    print(f"300 s at 0.1 s communication steps (library's compiled free run: {lib:.4f} s)")
    row("C host, whole run (instantiate to free)", lambda m: m["c300"])
    row("C host, the doStep + getReal loop", lambda m: m["c300_loop"])
    row("C host whole run / library (target <= 1.2)", lambda m: m["c300"] / lib, "{:.2f}")
    row("fmpy.simulate_fmu", lambda m: m["f300"])
    print("30 s at 1 ms against 30 s at 0.1 s communication steps")
    row("C host, whole run: at 1 ms", lambda m: m["c30f"])
    row("C host, whole run: at 0.1 s", lambda m: m["c30"])
    row("C host, whole run: ratio", lambda m: m["c30f"] / m["c30"], "{:.1f}")
    row("fmpy: at 1 ms", lambda m: m["f30f"])
    print("the FMU file")
    row("size (target <= 2 MB)", lambda m: m["size"] / 1e6, "{:.3f} MB")
    print("accuracy against the library at rtol 1e-13 (largest error relative to each signal's size)")
    row("FMU (C host), 300 s at 0.1 s", lambda m: error(m["cols300"], tight, R_e), "{:.2e}")
    row("FMU (C host), 30 s at 1 ms", lambda m: error(m["cols_fine"], tight_fine, R_e), "{:.2e}")
    print(f"  {'library free run, 300 s at 0.1 s':<56}{error(columns(lib300), tight, R_e):>18.2e}")


if __name__ == "__main__":
    main()
