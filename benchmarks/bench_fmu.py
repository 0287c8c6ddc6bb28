"""FMU benchmark: Case I, 300 s, 0.1 s communication step, through fmpy.simulate_fmu.

    python benchmarks/bench_fmu.py

Prints the FMU's wall time and its ratio to the library's own simulation of the same run,
measured in this one run: against the library stepping to each 0.1 s point without passing it
(what the FMU must do, so the ratio is the FMI layers' overhead) and against the library's
free run sampled by dense output.
"""

import subprocess
import sys
import tempfile
import time
from pathlib import Path

from fmpy import simulate_fmu

from cablestation import coords, propagator, responses
from cablestation import equilibrium as eqm
from cablestation.caseio import load_case
from cablestation.fmu import build
from cablestation.nonlinear import Model


def best_of(f, n=3):
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        f()
        times.append(time.perf_counter() - t0)
    return min(times)


def main():
    case = load_case("fig3")
    e = eqm.solve(case)
    q0, qdot0 = responses.initial_q(e, case.scenario("case1"))
    grid = responses.time_grid(300.0, 0.1)
    outputs = ["q[1]", "q[2]", "q[4]", "q[7]", "separation", "tension[1]"]
    with tempfile.TemporaryDirectory() as tmp:
        path = build(case, Path(tmp) / "CableStation.fmu", scenario="case1")
        fmu = best_of(lambda: simulate_fmu(str(path), stop_time=300.0, step_size=0.1, output_interval=0.1,
                                           output=outputs))
        init = best_of(lambda: simulate_fmu(str(path), stop_time=0.1, step_size=0.1, output=outputs))
        cold = subprocess.run([sys.executable, "-c", (
            "import time; t0 = time.perf_counter(); from fmpy import simulate_fmu; "
            f"simulate_fmu({str(path)!r}, stop_time=300.0, step_size=0.1, output_interval=0.1, output={outputs!r}); "
            "print(time.perf_counter() - t0)")], capture_output=True, text=True, check=True)
        cold = float(cold.stdout.split()[-1])

    def stepped():
        model = Model(case)
        y0 = coords.state_from_q(e, case.Omega, q0, qdot0)
        prop = propagator.Propagator(model, 0.0, y0, 1e-10, propagator.tolerance_scale(case, e, y0))
        for tk in grid[1:]:
            prop.advance(tk)
    lib_stepped = best_of(stepped)
    lib_free = best_of(lambda: responses.simulate_nonlinear(case, e, q0, qdot0, grid, rtol=1e-10))
    print("CableStation FMU, Case I, 300 s, 0.1 s steps, rtol 1e-10, through fmpy.simulate_fmu")
    print(f"  FMU run, warm (modules already imported): {fmu:.3f} s   (target <= 1 s)")
    print(f"  FMU run, cold (fresh process, incl. imports of fmpy, numpy, scipy): {cold:.3f} s")
    print(f"    a 0.1 s run, warm: {init:.3f} s (instantiation and initialisation)")
    print(f"  library, stepping to each 0.1 s point:    {lib_stepped:.3f} s   FMU / library = {fmu / lib_stepped:.2f}")
    print(f"  library, free run + dense output:         {lib_free:.3f} s   FMU / library = {fmu / lib_free:.2f}"
          "   (target <= 1.5)")


if __name__ == "__main__":
    main()
