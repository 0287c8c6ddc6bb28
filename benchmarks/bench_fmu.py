"""FMU benchmark: Case I through fmpy.simulate_fmu (the native FMI layer and the slave), beside
the library, all measured in this one run.

    python benchmarks/bench_fmu.py

Prints
- 300 s at 0.1 s communication steps: the FMU against the library's free run sampled on the
  same grid (target: FMU / library <= 1.5), and both runs' accuracy against a tight
  reference (the library at rtol 1e-13);
- 30 s at 1 ms communication steps against the same 30 s at 0.1 s steps (target <= 10), with
  the 1 ms run's accuracy;
- the cost of one communication step at 1 ms split into fmi2DoStep and fmi2GetReal of the
  outputs, and the bare cost of a call through the native layer (fmi2GetReal of a parameter).
Each figure is the best of a few repeats (the machine is shared).
"""

import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave

from cablestation import equilibrium as eqm
from cablestation import responses
from cablestation.caseio import load_case
from cablestation.fmu import build

OUTPUTS = ["q[1]", "q[2]", "q[4]", "q[7]", "separation", "tension[1]"]
RTOL = 1e-10


def best_of(f, n=3):
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        result = f()
        times.append(time.perf_counter() - t0)
    return min(times), result


def fmu_run(path, stop, step):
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


def per_call(path, n=3000, step=1e-3):
    """Seconds per fmi2DoStep, per fmi2GetReal of OUTPUTS, and per fmi2GetReal of one parameter."""
    md = read_model_description(str(path))
    vr = {v.name: v.valueReference for v in md.modelVariables}
    unzipdir = extract(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipdir, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="bench")
    fmu.instantiate()
    fmu.setupExperiment(tolerance=RTOL, startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    outs, param = [vr[o] for o in OUTPUTS], [vr["spin_rate"]]
    t = 0.0
    t0 = time.perf_counter()
    for _ in range(n):
        fmu.doStep(currentCommunicationPoint=t, communicationStepSize=step)
        t += step
    do_step = (time.perf_counter() - t0) / n
    t0 = time.perf_counter()
    for _ in range(n):
        fmu.doStep(currentCommunicationPoint=t, communicationStepSize=step)
        fmu.getReal(outs)
        t += step
    get_real = (time.perf_counter() - t0) / n - do_step
    t0 = time.perf_counter()
    for _ in range(n):
        fmu.getReal(param)
    bare = (time.perf_counter() - t0) / n
    fmu.terminate()
    fmu.freeInstance()
    fmu.freeLibrary()
    shutil.rmtree(unzipdir, ignore_errors=True)
    return do_step, get_real, bare


def main():
    case = load_case("fig3")
    e = eqm.solve(case)
    q0, qdot0 = responses.initial_q(e, case.scenario("case1"))
    with tempfile.TemporaryDirectory() as tmp:
        path = build(case, Path(tmp) / "CableStation.fmu", scenario="case1", rtol=RTOL)
        fmu_run(path, 0.1, 0.1)                                     # imports, first instantiation
        grid = responses.time_grid(300.0, 0.1)
        t_fmu300, cols300 = best_of(lambda: fmu_run(path, 300.0, 0.1))
        t_lib300, lib300 = best_of(lambda: responses.simulate_nonlinear(case, e, q0, qdot0, grid, rtol=RTOL))
        t_coarse, cols_coarse = best_of(lambda: fmu_run(path, 30.0, 0.1))
        t_fine, cols_fine = best_of(lambda: fmu_run(path, 30.0, 1e-3), n=2)
        do_step, get_real, bare = per_call(path)
    tight = columns(responses.simulate_nonlinear(case, e, q0, qdot0, grid, rtol=1e-13))
    tight_fine = columns(responses.simulate_nonlinear(case, e, q0, qdot0, cols_fine["time"], rtol=1e-13))
    R_e = e.separation
    print(f"CableStation FMU, Case I, rtol {RTOL}, through fmpy.simulate_fmu (Python {sys.version.split()[0]})")
    print(f"  300 s at 0.1 s steps: FMU {t_fmu300:.3f} s, library free run {t_lib300:.3f} s, "
          f"FMU / library = {t_fmu300 / t_lib300:.2f}   (target <= 1.5)")
    print(f"    error against rtol 1e-13 (largest, relative to each signal's size): "
          f"FMU {error(cols300, tight, R_e):.2e}, "
          f"library {error(columns(lib300), tight, R_e):.2e}")
    print(f"  30 s at 1 ms steps {t_fine:.3f} s, at 0.1 s steps {t_coarse:.3f} s, "
          f"ratio = {t_fine / t_coarse:.1f}   (target <= 10)")
    print(f"    error of the 1 ms run against rtol 1e-13: {error(cols_fine, tight_fine, R_e):.2e}")
    print(f"  one 1 ms communication step: fmi2DoStep {do_step * 1e6:.0f} us, fmi2GetReal of {len(OUTPUTS)} "
          f"outputs {get_real * 1e6:.0f} us (the outputs of the new point), fmpy's own work "
          f"{(t_fine / 30000 - do_step - get_real) * 1e6:.0f} us; a bare call through the native layer "
          f"{bare * 1e6:.1f} us")


if __name__ == "__main__":
    main()
