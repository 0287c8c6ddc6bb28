"""The native core's heavy-cable equilibrium (core/design.heavy_equilibrium) against the library's
(equilibrium.solve), on fig3 with cables of 1 kg and 200 kg in 20 segments (237 + 80 unknowns in
the mixed form) and 200 kg in 7.

    PYTHONPATH=. python benchmarks/bench_core_heavy.py            # compiled and plain Python
    PYTHONPATH=. python benchmarks/bench_core_heavy.py --no-plain # compiled only (plain Python: ~10 s a case)

Prints per case: the unknowns, the Newton iterations and continuation steps of both, the largest
difference of p, the nodes (relative to |R|) and the segment tensions (relative to the largest),
and wall times: heavy_equilibrium alone (after equilibrium), compiled (best of 5, after a
warm-up that compiles it) and plain Python (one run), and the library's whole solve (best of 3).
"""

import argparse
import time
from dataclasses import replace

import numpy as np

from cablestation import equilibrium as eqm
from cablestation.caseio import load_case
from cablestation.core import design as D
from cablestation.core import kernel


def heavy(case, mass, segments):
    return replace(case, cable_mass=np.full(case.N, float(mass)), segments=np.full(case.N, segments), declared=None)


def run(core, case):
    """(status, p, X, ts, info, seconds of heavy_equilibrium)."""
    P = np.zeros(kernel.params_size(case.N))
    core.to_params(D.design_from_case(case), case.N, P)
    N, n, S, nz = D.heavy_sizes(P)
    p, tensions, active, info = np.zeros(9), np.zeros(N), np.zeros(N), np.zeros(D.INFO_SIZE)
    core.equilibrium(P, eqm.DEFAULT_TOL, eqm.DEFAULT_MAX_ITER, p, tensions, active, info)
    X, ts, work = np.zeros(3 * n), np.zeros(S), np.zeros(D.heavy_work_size(N, n))
    t0 = time.perf_counter()
    status = core.heavy_equilibrium(P, eqm.DEFAULT_TOL, eqm.DEFAULT_MAX_ITER, p, X, ts, info, work)
    return status, p, X, ts, info, time.perf_counter() - t0


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--no-plain", action="store_true", help="skip the plain-Python runs")
    args = ap.parse_args()
    from cablestation import compiled

    jit = compiled.core().design
    fig3 = load_case("fig3")
    print(f"{'case':<18}{'unknowns':>9}{'iter core/lib':>15}{'steps':>7}{'|dp|':>10}{'|dX|/R':>10}{'|dt|/t':>10}"
          f"{'compiled s':>12}{'plain s':>10}{'library s':>11}")
    for mass, M in ((1.0, 20), (200.0, 20), (200.0, 7)):
        case = heavy(fig3, mass, M)
        run(jit, case)                                        # compile
        best = min(run(jit, case)[-1] for _ in range(5))
        status, p, X, ts, info, _ = run(jit, case)
        plain = run(D, case)[-1] if not args.no_plain else float("nan")
        lib = []
        for _ in range(3):
            t0 = time.perf_counter()
            e = eqm.solve(case)
            lib.append(time.perf_counter() - t0)
        n = len(e.nodes)
        name = f"fig3 {mass:g} kg x {M}"
        print(f"{name:<18}{9 + 3 * n + 4 + n:>9}{f'{info[D.EQ_I_ITERATIONS]:.0f}/{e.iterations}':>15}"
              f"{f'{info[D.EQ_I_STEPS]:.0f}/{e.continuation_steps}':>7}{np.abs(p - e.p).max():>10.1e}"
              f"{np.abs(X - np.ravel(e.nodes)).max() / e.separation:>10.1e}"
              f"{np.abs(ts - e.segment_tensions).max() / np.abs(e.segment_tensions).max():>10.1e}"
              f"{best:>12.4f}{plain:>10.2f}{min(lib):>11.3f}", flush=True)
        if status != D.EQ_OK:
            print(f"  status {status}: {D.eq_text(status, info)}")


if __name__ == "__main__":
    main()
