"""The native FMU with heavy cables (issue 21, docs/fmu.md "Cables with mass"): its size, its
start, and Co-Simulation (the FMU's DOP853) against Model Exchange (the host's CVode, BDF) on
undamped and damped chains.

    PYTHONPATH=. python benchmarks/bench_fmu_heavy.py            # the figures of docs/performance.md
    PYTHONPATH=. python benchmarks/bench_fmu_heavy.py --quick    # fig3 200 kg x 4 only, 2 s spans

For each case (fig3 with 1 kg cables in 20 segments, the issue's; and 200 kg in 4): the build's
wall time (the core's object already in the cache: the first build on a machine adds minutes),
the .fmu's and the modelDescription.xml's size, the variables' count, fmpy's
read_model_description time, the initialisation (instantiate to exitInitializationMode: the
heavy equilibrium and M, C, K), and Case I over the span by Co-Simulation (output every 0.1 s)
and by Model Exchange with CVode at the same rtol (1e-10); with the cables damped (c = 50 N s/m)
the same pair again. All in one process, side by side; nothing is extrapolated.
"""

import argparse
import shutil
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import fmpy
import numpy as np
from fmpy.fmi2 import FMU2Slave

from cablestation.caseio import load_case
from cablestation.fmu import build


def fig3_heavy(mass, segments, damping=0.0):
    base = load_case("fig3")
    return replace(base, cable_mass=np.full(4, mass), segments=np.full(4, segments), declared=None,
                   damping=np.full(4, damping), name=f"fig3_{mass:g}kg_x{segments}" + ("_damped" if damping else ""))


def initialisation_time(path):
    md = fmpy.read_model_description(str(path))
    unzipped = fmpy.extract(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="bench")
    t0 = time.perf_counter()
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    dt = time.perf_counter() - t0
    fmu.terminate()
    fmu.freeInstance()
    shutil.rmtree(unzipped, ignore_errors=True)
    return dt


def runs(path, span):
    out = ["separation", "tension[1]"]
    t0 = time.perf_counter()
    cs = fmpy.simulate_fmu(str(path), stop_time=span, step_size=0.1, output_interval=0.1, output=out)
    t_cs = time.perf_counter() - t0
    t0 = time.perf_counter()
    try:
        me = fmpy.simulate_fmu(str(path), fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-10,
                               stop_time=span, output_interval=0.1, output=out)
    except RuntimeError as exc:            # fmpy's CVode gives up after its mxstep (500) steps per output interval
        return t_cs, time.perf_counter() - t0, f"CVode stopped: {str(exc).split(': ', 1)[-1].strip()}"
    t_me = time.perf_counter() - t0
    n = min(len(cs["time"]), len(me["time"]))
    return t_cs, t_me, float(np.abs(cs["separation"][:n] - me["separation"][:n]).max())


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    span = 2.0 if args.quick else 10.0
    cases = [(200.0, 4)] if args.quick else [(200.0, 4), (1.0, 20)]
    with tempfile.TemporaryDirectory() as tmp:
        for mass, segments in cases:
            for damping in (0.0, 50.0):
                case = fig3_heavy(mass, segments, damping)
                t0 = time.perf_counter()
                path = build(case, Path(tmp) / f"{case.name}.fmu", scenario="case1", engine="native")
                t_build = time.perf_counter() - t0
                if damping == 0.0:
                    import zipfile
                    xml = zipfile.ZipFile(path).getinfo("modelDescription.xml").file_size
                    t0 = time.perf_counter()
                    md = fmpy.read_model_description(str(path))
                    t_md = time.perf_counter() - t0
                    print(f"{case.name}: {md.numberOfContinuousStates} states, {len(md.modelVariables)} variables; "
                          f"build {t_build:.1f} s, .fmu {path.stat().st_size / 1e6:.2f} MB, modelDescription.xml "
                          f"{xml / 1e6:.1f} MB, read_model_description {t_md:.2f} s, initialisation "
                          f"{initialisation_time(path):.3f} s")
                t_cs, t_me, diff = runs(path, span)
                me = (f"{t_me:.2f} s (ME/CS {t_me / t_cs:.2f}); |separation ME - CS| <= {diff:.1e} m"
                      if isinstance(diff, float) else f"{diff} (after {t_me:.2f} s)")
                print(f"  {'damped c = 50 N s/m' if damping else 'undamped'}, Case I over {span:g} s: "
                      f"Co-Simulation (DOP853) {t_cs:.2f} s, Model Exchange (CVode, rtol 1e-10) {me}")


if __name__ == "__main__":
    main()
