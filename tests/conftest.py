"""Shared fixtures and hypothesis strategies: small model systems reused across tests."""

import numpy as np
import pytest
from hypothesis import strategies as st

from cablestation.case import Body, Case
from cablestation.caseio import load_case
from cablestation.rotations import expm_skew

FT = 0.3048  # exact, by definition of the international foot


@pytest.fixture(scope="session", autouse=True)
def cache_dir(tmp_path_factory):
    """One cache folder for the whole test session (kernel copies, numba's cache, the
    ahead-of-time module, pint's unit factors), never the user's ~/.cache: the folder in
    CABLESTATION_CACHE_DIR if the run sets one (to keep compiled code between runs), else a
    new one. Subprocesses the tests start inherit it."""
    import os
    from pathlib import Path

    given = os.environ.get("CABLESTATION_CACHE_DIR")
    path = Path(given) if given else tmp_path_factory.mktemp("cablestation-cache")
    with pytest.MonkeyPatch.context() as mp:
        mp.setenv("CABLESTATION_CACHE_DIR", str(path))
        yield path


@pytest.fixture(scope="session")
def fig3():
    return load_case("fig3")


def rotated_inertia(J, v):
    """Inertia with principal moments J about axes turned by rotation vector v."""
    Rm = expm_skew(v)
    return Rm @ np.diag(J) @ Rm.T


def general_case(tension_only=False):
    """A lopsided case: products of inertia, unequal stiffnesses and lengths, non-parallel cables."""
    return Case(
        name="general",
        body1=Body(30000.0, rotated_inertia([5.4e5, 2.3e6, 2.6e6], [0.05, -0.03, 0.04])),
        body2=Body(18000.0, rotated_inertia([3.0e5, 1.2e6, 1.4e6], [-0.02, 0.06, 0.01])),
        a=np.array([[10.7, 3.0, 3.2], [10.7, -3.4, 2.8], [10.0, -3.0, -3.0], [11.0, 3.1, -2.9]]),
        b=np.array([[-10.0, 4.0, 3.5], [-10.5, -3.6, 3.4], [-10.3, -3.0, -3.3], [-10.7, 3.0, -3.1]]),
        AE=np.array([2.2e5, 3.0e5, 1.8e5, 2.6e5]),
        l0=np.array([36.0, 36.3, 35.8, 36.1]),
        Omega=0.1, tension_only=tension_only)


@st.composite
def cases(draw):
    """Random valid cases: products of inertia, 3-6 cables of unequal stiffness, not parallel."""
    f = st.floats

    def body():
        J1 = draw(f(1e5, 1e6))
        J2 = draw(f(1.5e6, 3e6))
        J3 = draw(f(J2 * 1.02, min(J1 + J2, 4e6)))
        v = np.array([draw(f(-0.08, 0.08)) for _ in range(3)])
        return Body(draw(f(1e4, 1e5)), rotated_inertia([J1, J2, J3], v))

    n = draw(st.integers(3, 6))
    angles = np.sort(np.array([draw(f(0, 2 * np.pi)) for _ in range(n)]))
    if np.min(np.diff(np.r_[angles, angles[0] + 2 * np.pi])) < 0.6:
        angles = np.linspace(0, 2 * np.pi, n, endpoint=False) + angles[0]
    rad1, rad2 = draw(f(3.0, 6.0)), draw(f(3.0, 6.0))
    a = np.column_stack([np.full(n, draw(f(5.0, 15.0))), rad1 * np.cos(angles), rad1 * np.sin(angles)])
    b = np.column_stack([np.full(n, -draw(f(5.0, 15.0))), rad2 * np.cos(angles), rad2 * np.sin(angles)])
    a[:, 0] += [draw(f(-0.5, 0.5)) for _ in range(n)]
    l0 = np.array([draw(f(30.0, 40.0)) for _ in range(n)])
    l0 = np.mean(l0) * (1 + 0.01 * (l0 - np.mean(l0)) / 10)
    AE = np.array([draw(f(1e5, 5e5)) for _ in range(n)])
    return Case(name="random", body1=body(), body2=body(), a=a, b=b, AE=AE, l0=l0,
                Omega=draw(f(0.05, 0.15)) * draw(st.sampled_from([1, -1])), tension_only=False)
