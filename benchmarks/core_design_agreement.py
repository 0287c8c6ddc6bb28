"""How closely core/design.py follows the library, and what compiling it costs; prints figures.

    python benchmarks/core_design_agreement.py [n_designs]

Max deviations of the core's equilibrium (plain Python; the compiled path gives the same bits,
tests/test_core_design.py) from equilibrium.solve over fig3, the general case (two-sided and
tension-only) and n_designs generated designs (tests/design_corpus.py, seed 7); of to_params from
kernel.params, initial_state from coords.state_from_q and tolerance_scale from
propagator.tolerance_scale. Then the time to compile the module with numba in a fresh cache
folder (wall and CPU: the machine may be shared).
"""

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "tests"))

from test_core_design import _library_params, core_equilibrium, designs, floor_effect, params_of  # noqa: E402

from cablestation import coords, propagator  # noqa: E402
from cablestation import equilibrium as eqm  # noqa: E402
from cablestation.caseio import load_case  # noqa: E402
from cablestation.core import design as D  # noqa: E402
from cablestation.core import kernel  # noqa: E402

from conftest import general_case  # noqa: E402

COMPILE = """
import sys, time, numpy as np
sys.path.insert(0, sys.argv[1])
from test_core_design import jitted_copy, params_of
from cablestation.caseio import load_case
from cablestation.core import design as D
c = load_case("fig3")
w, u = time.time(), time.process_time()
J = jitted_copy()
P = params_of(c)
p, t, a, info = np.zeros(9), np.zeros(4), np.zeros(4), np.zeros(D.INFO_SIZE)
J.equilibrium(P, 1e-10, 50, p, t, a, info)
J.validate(D.design_from_case(c), 4, np.zeros((4, 5)))
J.to_params(D.design_from_case(c), 4, P)
y, s = np.zeros(20), np.zeros(20)
J.initial_state(P, p, np.zeros(9), np.zeros(9), y)
J.tolerance_scale(P, p, y, s)
print(f"compiling the module (numba, fresh cache): {time.time() - w:.1f} s wall, {time.process_time() - u:.1f} s CPU")
"""


def main(size):
    cases = [load_case("fig3"), general_case(), general_case(True), *designs(size)]
    ang = rr = tr = tr_floor = inv = prm = ys = ts = 0.0
    n_floor = 0
    rng = np.random.default_rng(1)
    for c in cases:
        e = eqm.solve(c)
        status, p, t, active, info = core_equilibrium(D, c)
        ang = max(ang, np.abs(p[eqm.ANGLES] - e.p[eqm.ANGLES]).max())
        rr = max(rr, np.abs(p[3:6] - e.R).max() / e.separation)
        _, dt = floor_effect(c, e)
        n_floor += bool(np.any(np.abs(t - e.tensions) > 1e-12 * np.abs(e.tensions)))
        tr = max(tr, np.abs(t - e.tensions).max() / np.abs(e.tensions).max())
        tr_floor = max(tr_floor, (np.abs(t - e.tensions) / dt).max())
        ref, P = _library_params(c), params_of(c)
        o = np.r_[kernel.P_I1INV:kernel.P_I1INV + 9, kernel.P_I2INV:kernel.P_I2INV + 9]
        inv = max(inv, np.abs(P[o] - ref[o]).max() / np.abs(ref[o]).max())
        rest = np.setdiff1d(np.arange(len(ref)), o)
        prm = max(prm, (np.abs(P[rest] - ref[rest]) / np.maximum(np.abs(ref[rest]), 1e-300)).max())
        dq, dqdot = rng.normal(size=9) * 0.05, rng.normal(size=9) * 0.01
        y, yr = np.zeros(20), coords.state_from_q(e, c.Omega, dq, dqdot)
        D.initial_state(P, np.array(e.p), dq, dqdot, y)
        ys = max(ys, np.abs(y - yr).max() / np.abs(yr).max())
        s, sr = np.zeros(20), propagator.tolerance_scale(c, e, yr)
        D.tolerance_scale(P, np.array(e.p), yr, s)
        ts = max(ts, (np.abs(s - sr) / sr).max())
    print(f"equilibrium over {len(cases)} designs: angles {ang:.2g} rad, R {rr:.2g} |R|, tensions {tr:.2g} of the "
          f"largest; {n_floor} designs with a tension beyond 1e-12 relative, all within {tr_floor:.2g} of the "
          "rounding floor's effect")
    print(f"to_params {prm:.2g} relative (inverses {inv:.2g} of their largest entry), initial_state {ys:.2g} of "
          f"the largest entry, tolerance_scale {ts:.2g} relative")
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "CABLESTATION_CACHE_DIR": cache}
        subprocess.run([sys.executable, "-c", COMPILE, str(HERE.parent / "tests")], env=env, check=True)


if __name__ == "__main__":
    main(int(sys.argv[1]) if len(sys.argv) > 1 else 60)
