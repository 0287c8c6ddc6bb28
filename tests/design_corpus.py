"""A seeded generator of the designs users write, for the design-space tests and the benchmark.

Each design draws: 2-12 cables on rings of 1-20 m (angles jittered), parallel, twisted (body 2's
pattern turned up to ±1 rad about x), converging (ring radii differing up to 3x) or both; AE
from 1e4 to 1e8 N (four decades, ±30 % between cables); l0 from 20 to 500 m (tension-only
cables cut within 1 %, two-sided ones within the spin stretch); body masses from 1e3 to 1e6 kg
with a mass ratio up to 100 either way; full inertia tensors (principal axes turned up to
0.3 rad, the spin axis the major one, gyration radii 0.5-2 ring radii); tension-only or
two-sided cables; and the spin rate from m Ω² / Σk in [1e-10, 0.3] (log-uniform), or beyond
the centrifugal limit (m Ω² / Σk in [1, 3]) when ``beyond``.
"""

import numpy as np

from cablestation.case import Body, Case
from cablestation.rotations import expm_skew

LAYOUTS = ("parallel", "twisted", "converging", "twisted+converging")


def _body(rng, mass, radius):
    j1, j2 = rng.uniform(0.2, 1.0, 2)
    j3 = rng.uniform(1.1 * max(j1, j2), max(j1 + j2, 1.2 * max(j1, j2)))
    J = mass * (radius * rng.uniform(0.5, 2.0)) ** 2 * np.array([j1, j2, j3])
    Rm = expm_skew(rng.uniform(-1, 1, 3) * 0.3 / np.sqrt(3))
    return Body(float(mass), Rm @ np.diag(J) @ Rm.T)


def design(rng, beyond=False, index=0, self_stressed=False):
    """One random valid Case (see the module docstring); ``self_stressed`` cuts two-sided cables
    to within 1 % too, whatever the spin stretch."""
    n = int(rng.integers(2, 13))
    layout = LAYOUTS[int(rng.integers(len(LAYOUTS)))]
    r1 = 10 ** rng.uniform(0.0, 1.3)
    r2 = r1 * (10 ** rng.uniform(-0.48, 0.48) if "converging" in layout else 1.0)
    twist = rng.uniform(-1.0, 1.0) if "twisted" in layout else 0.0
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False) + rng.uniform(-0.2, 0.2, n) * (2 * np.pi / n) / 2
    ring = np.column_stack([np.zeros(n), np.cos(ang), np.sin(ang)])
    a = r1 * ring + [rng.uniform(1.0, 20.0), 0.0, 0.0]
    b = r2 * (expm_skew([twist, 0.0, 0.0]) @ ring.T).T + [-rng.uniform(1.0, 20.0), 0.0, 0.0]
    lateral = np.linalg.norm((b - a)[:, 1:], axis=1).max()
    tension_only = bool(rng.random() < 0.5)
    ratio = rng.uniform(1.0, 3.0) if beyond else 10 ** rng.uniform(-10, np.log10(0.3))
    # Tension-only cables are cut to within 1 %; two-sided ones (rods) to within the spin stretch,
    # or more than N > 6 of them would be a prestressed structure (see self_stressed).
    spread = 0.01 if tension_only or self_stressed else min(0.01, 0.3 * ratio)
    l0 = max(10 ** rng.uniform(np.log10(20), np.log10(500)), 2.0 * lateral) * (1 + rng.uniform(-spread, spread, n))
    AE = 10 ** rng.uniform(4, 8) * rng.uniform(0.7, 1.3, n)
    m1 = 10 ** rng.uniform(3, 6)
    m2 = m1 / 10 ** rng.uniform(-2, 2)
    body1, body2 = _body(rng, m1, r1), _body(rng, m2, r2)
    m, k_sum = m1 * m2 / (m1 + m2), float(np.sum(AE / l0))
    Omega = np.sqrt(ratio * k_sum / m) * (1 if rng.random() < 0.5 else -1)
    return Case(name=f"design{index}-{layout}-N{n}", body1=body1, body2=body2, a=a, b=b, AE=AE, l0=l0,
                Omega=float(Omega), tension_only=tension_only, description=f"m Omega^2 / sum k = {ratio:.3g}")


def corpus(size, seed=7, beyond=False, self_stressed=False):
    """``size`` designs from one seed (reproducible)."""
    rng = np.random.default_rng(seed)
    return [design(rng, beyond, i, self_stressed) for i in range(size)]
