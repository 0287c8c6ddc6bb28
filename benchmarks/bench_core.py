"""Benchmarks of the physics core; prints its figures (never run as timed tests).

    python benchmarks/bench_core.py

Each figure is the best of several repeats (wall time on a shared machine varies); ratios
quoted from one run compare things measured in that run.
"""

import sys
import time
import timeit
from pathlib import Path

import numpy as np

from cablestation import CablestationError, coords, propagator, responses
from cablestation import equilibrium as eqm
from cablestation.case import Case
from cablestation.caseio import load_case
from cablestation.nonlinear import Model


def best(f, number, repeat=7):
    return min(timeit.repeat(f, number=number, repeat=repeat)) / number


def many_cables(base, n):
    """fig3's bodies with n cables spread round a 10 ft ring (same total stiffness)."""
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    ring = 10 * 0.3048 * np.column_stack([np.zeros(n), np.cos(ang), np.sin(ang)])
    a = ring + [base.a[0, 0], 0, 0]
    b = ring + [base.b[0, 0], 0, 0]
    return Case(name=f"ring{n}", body1=base.body1, body2=base.body2, a=a, b=b,
                AE=np.full(n, base.AE[0] * 4 / n), l0=np.full(n, base.l0[0]), Omega=base.Omega)


def main():
    fig3 = load_case("fig3")
    print("cablestation core benchmarks")
    for case in (fig3, many_cables(fig3, 1000)):
        e = eqm.solve(case)
        model = Model(case)
        y = coords.state_from_q(e, case.Omega, np.full(9, 0.01), np.full(9, 0.001))
        t = best(lambda model=model, y=y: model.rhs(0.0, y), 2000)
        target = 25e-6 if case.N == 4 else 300e-6
        print(f"  rhs, N = {case.N:4d}: {t * 1e6:8.1f} us   (target <= {target * 1e6:.0f} us)")
    t = best(lambda: eqm.solve(fig3), 20)
    print(f"  equilibrium solve, fig3: {t * 1e3:.2f} ms   (target <= 5 ms)")
    corpus_times()
    e = eqm.solve(fig3)
    q0, qdot0 = responses.initial_q(e, fig3.scenario("case1"))
    y0 = coords.state_from_q(e, fig3.Omega, q0, qdot0)
    grid = responses.time_grid(300.0, 0.1)

    def integrate(rtol):
        prop = propagator.Propagator(Model(fig3), 0.0, y0, rtol, propagator.tolerance_scale(fig3, e, y0))
        return prop.run(grid), prop.nfev

    walls = []
    for _ in range(5):
        t0 = time.perf_counter()
        Y10, nfev10 = integrate(1e-10)
        walls.append(time.perf_counter() - t0)
    Y13, nfev13 = integrate(1e-13)
    print(f"  Case I, 300 s, rtol 1e-10 (outputs every 0.1 s): {min(walls):.3f} s, {nfev10} rhs evaluations"
          f"   (target <= 0.3 s)")
    err = np.abs(Y10 - Y13)
    scale = propagator.tolerance_scale(fig3, e, y0)
    d_omega = max(err[:, 4:7].max(), err[:, 17:20].max())
    d_quat = max(err[:, 0:4].max(), err[:, 13:17].max())
    print(f"  accuracy against rtol 1e-13: max |dR| = {err[:, 7:10].max():.2e} m, "
          f"max |d omega| = {d_omega:.2e} rad/s, max |d quaternion| = {d_quat:.2e}, "
          f"max scaled error = {(err / scale).max():.2e}")
    t0 = time.perf_counter()
    prop = propagator.Propagator(Model(fig3), 0.0, y0, 1e-10, propagator.tolerance_scale(fig3, e, y0))
    for tk in grid[1:]:
        prop.advance(tk)
    t_adv = time.perf_counter() - t0
    print(f"  Case I stepped to each 0.1 s point without passing it (as the FMU does): {t_adv:.3f} s, "
          f"{prop.nfev} rhs evaluations; {t_adv / min(walls):.1f}x the free run")


def corpus_times(size=200, seed=7):
    """Solve times over the generated design corpus of tests/test_design_space.py (one run each)."""
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
    from design_corpus import corpus
    times, continued, failed = [], 0, []
    for case in corpus(size, seed=seed):
        t0 = time.perf_counter()
        try:
            e = eqm.solve(case)
        except CablestationError as exc:
            failed.append(f"{case.name}: {type(exc).__name__}")
            continue
        times.append(time.perf_counter() - t0)
        continued += e.continuation_steps > 0
    times = np.array(times)
    worst = int(np.argmax(times))
    print(f"  equilibrium solve, generated corpus of {size} designs (seed {seed}): {len(times)} solved, "
          f"{len(failed)} failed {failed}; median "
          f"{np.median(times) * 1e3:.1f} ms, 90th percentile {np.percentile(times, 90) * 1e3:.0f} ms, worst "
          f"{times[worst] * 1e3:.0f} ms; {continued} needed continuation")


if __name__ == "__main__":
    main()
