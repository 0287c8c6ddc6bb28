"""The library's face: Station, its results, the checks at the door, frozen data."""

import doctest
import re
from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_array_equal

import cablestation as cs
from cablestation import api, responses
from cablestation import equilibrium as eqm

from conftest import general_case

README = Path(__file__).resolve().parent.parent / "README.md"


def test_readme_library_example_runs(tmp_path, monkeypatch, capsys):
    text = README.read_text()
    section = text[text.index("## Use as a library"):]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    assert len([line for line in code.splitlines() if line.strip()]) <= 10
    monkeypatch.chdir(tmp_path)
    exec(compile(code, "README.md (Use as a library)", "exec"), {})
    out = capsys.readouterr().out
    assert "R_e = 58.1205 m" in out                          # README's table, from the paper's 190.68 ft
    table = np.genfromtxt(tmp_path / "case1_compare.csv", delimiter=",", names=True)
    assert len(table) == 3001 and table["time"][-1] == 300.0


def test_api_docstring_examples():
    result = doctest.testmod(api, optionflags=doctest.ELLIPSIS)
    assert result.attempted >= 3 and result.failed == 0


def test_station_computes_each_model_once_about_a_true_equilibrium(fig3):
    st = cs.Station(fig3)
    assert st.equilibrium is st.equilibrium and st.linear.equilibrium is st.equilibrium
    assert st.modes() is st.modes()
    # An equilibrium by its definition, not by the solver: the nonlinear RHS (eqs 1-15) vanishes
    # there but for the spin (the quaternions turn at Omega, the rest stands still).
    from cablestation.coords import state_from_q
    from cablestation.nonlinear import SLICES, Model
    y = state_from_q(st.equilibrium, fig3.Omega, np.zeros(9), np.zeros(9))
    dy = Model(fig3).rhs(0.0, y)
    for part in ("omega1", "R", "Rdot", "omega2"):
        assert np.abs(dy[getattr(SLICES, part)]).max() < 1e-9 * max(1.0, np.abs(y).max()), part
    # The paper's R_e = 190.68 ft for Fig. 3's design, given to 0.01 ft.
    assert st.equilibrium.separation == pytest.approx(190.68 * 0.3048, abs=0.005 * 0.3048)
    assert cs.Station("fig3").case.name == "fig3"              # by name as well as by Case


def _exact_linear(lm, x0, t):
    """x(t) = exp(F t) x0 at each time, straight from the matrix exponential (no stepping)."""
    from scipy.linalg import expm
    F, _ = lm.state_space()
    return np.array([expm(F * tk) @ x0 for tk in t])


@pytest.mark.parametrize("model", ["nonlinear", "linear"])
def test_simulate_gives_the_models_response_with_a_table(model, tmp_path):
    # A generated design, not the paper's: products of inertia, unequal non-parallel cables.
    case = general_case(tension_only=True)
    st = cs.Station(case)
    q0 = np.array([0.01, -0.02, 0.005, 0.1, -0.05, 0.08, -0.01, 0.015, 0.02])
    t = np.linspace(0.0, 20.0, 41)
    r = st.simulate(model=model, q0=q0, t=t)
    assert isinstance(r, responses.Response) and r.model == model
    assert_array_equal(r.t, t)
    assert np.abs(r.q[0] - q0).max() < 1e-12 and np.abs(r.qdot[0]).max() < 1e-12
    if model == "linear":
        x = _exact_linear(st.linear, np.r_[q0, np.zeros(9)], t)
        assert np.abs(np.c_[r.q, r.qdot] - x).max() < 1e-10 * np.abs(x).max()
    else:
        # Undamped, no torque: energy and inertial angular momentum are invariants (eqs 1-15).
        assert np.abs(r.energy - r.energy[0]).max() < 1e-8 * abs(r.energy[0])
        assert np.abs(r.H - r.H[0]).max() < 1e-8 * np.abs(r.H[0]).max()
    path = r.to_csv(tmp_path / "r.csv")
    table = np.genfromtxt(path, delimiter=",", names=True)
    assert table.dtype.names == tuple(r.columns())
    assert len(table.dtype.names) == 2 + 9 + 6 + case.N
    assert_array_equal(table["r1"], r.q[:, 3])                 # repr() keeps every digit
    assert_array_equal(table[f"tension_{case.N}"], r.tensions[:, -1])
    assert r.units()["omega2_3"] == "rad/s" and r.units()["r2"] == "m" and r.units()["theta1"] == "rad"


def test_the_linear_response_on_a_long_uniform_grid_is_the_exact_one(fig3):
    # 3,000 steps in blocks of matrix products, with constant torques, against exp(F t) of the
    # augmented system at each time: the exact solution, to the round-off of 3,000 products.
    from scipy.linalg import expm
    st = cs.Station(fig3)
    q0, qdot0 = st.initial_conditions("case1")
    T = np.array([[0.0, 50.0, -20.0], [10.0, 0.0, 30.0]])
    r = st.simulate("case1", model="linear", t_end=300.0, dt=0.1, torques=T)
    F, G = st.linear.state_space()
    big = np.zeros((24, 24))
    big[:18, :18], big[:18, 18:] = F, G
    x0 = np.r_[q0, qdot0, T.ravel()]
    for k in (1, 7, 1000, 2999, 3000):
        x = (expm(big * r.t[k]) @ x0)[:18]
        assert np.abs(np.r_[r.q[k], r.qdot[k]] - x).max() < 1e-9 * np.abs(x).max(), k


def test_to_dataframe_carries_the_units(fig3):
    pytest.importorskip("pandas", reason="pandas is optional; to_dataframe needs it")
    r = cs.Station(fig3).simulate("case1", t_end=2.0, dt=0.5)
    df = r.to_dataframe()
    assert list(df.columns) == list(r.columns()) and len(df) == 5
    assert_array_equal(df["separation"].to_numpy(), r.separation)
    assert df.attrs["units"]["tension_1"] == "N"


def test_compare_holds_both_models_and_the_metrics(fig3):
    st = cs.Station(fig3)
    c = st.compare("case1", t_end=30.0, dt=0.5)
    assert c.nonlinear.model == "nonlinear" and c.linear.model == "linear"
    cols = c.columns()
    # The paper's distance is |R| in the nonlinear model and |R_e| + e.r to first order in the
    # linear one, which differs from the linear |R_e + r| by less than |r|^2 / |R_e|.
    assert_array_equal(cols["distance_nonlinear"], c.nonlinear.separation)
    r = c.linear.q[:, 3:6]
    bound = np.sum(r ** 2, axis=1) / st.equilibrium.separation
    assert np.all(np.abs(cols["distance_linear"] - c.linear.separation) <= bound + 1e-12)
    d = np.abs(cols["distance_linear"] - cols["distance_nonlinear"])
    assert c.metrics["distance"] == pytest.approx((d.max(), np.sqrt(np.mean(d ** 2))), rel=1e-12)
    assert c.units()["distance_linear"] == "m" and c.units()["phi1_nonlinear"] == "rad"
    assert c.to_csv().splitlines()[0].startswith("time,distance_nonlinear,distance_linear,phi1_nonlinear")


BAD_INPUTS = [
    ({"t": [0.0, 2.0, 1.0]}, r"t: times must be strictly increasing; t\[2\] = 1.0 s follows t\[1\] = 2.0 s"),
    ({"t": [[0.0, 1.0]]}, r"t: expected a 1-D array of times, got shape \(1, 2\)"),
    ({"t": [0.0, np.nan]}, "t: all times must be finite"),
    ({"q0": np.zeros(8)}, r"q0: wrong shape; expected \(9,\) instead of \(8,\)"),
    ({"q0": [np.nan] * 9}, "q0: all entries must be finite"),
    ({"qdot0": "fast"}, "qdot0: expected numbers, got 'fast'"),
    ({"rtol": float("nan")}, "rtol: must be a number between 1e-14 and 0.01, got nan"),
    ({"rtol": 1.0}, "rtol: must be a number between"),
    ({"dt": 0.0}, "dt: must be a finite time > 0 s, got 0.0"),
    ({"t_end": 1.0, "dt": 2.0}, r"dt: must not exceed t_end = 1.0 s, got 2.0"),
    ({"t_end": float("inf")}, "t_end: must be a finite time > 0 s"),
    ({"model": "exact"}, "model: expected 'nonlinear' or 'linear', got 'exact'"),
    ({"torques": np.zeros((2, 2))}, r"torques: expected shape \(2, 3\) or \(\d+, 6\), got \(2, 2\)"),
    ({"model": "linear", "t": [0.0, 1.0], "torques": np.zeros((2, 6))},
     r"torques: the linear model takes constant torques of shape \(2, 3\)"),
    ({"scenario": "case1", "q0": np.zeros(9)}, "give a scenario or an initial condition q0, qdot0, not both"),
    ({"scenario": None}, r"scenario: give a scenario \(one of: case1, case2, deploy, cut1\) or q0, qdot0"),
    ({"scenario": 3}, "scenario: expected a scenario name or a Scenario, got 3"),
    ({"t": [0.0, 1.0], "t_end": 1.0}, "t: give the output times t, or t_end and dt, not both"),
]


@pytest.mark.parametrize("kwargs, errmsg", BAD_INPUTS)
def test_bad_inputs_are_refused_at_the_door(fig3, kwargs, errmsg):
    st = cs.Station(fig3)
    kwargs = {"scenario": None if ("q0" in kwargs or "qdot0" in kwargs) else "case1", **kwargs}
    if kwargs["scenario"] is None and "q0" not in kwargs and "qdot0" not in kwargs and "t" in kwargs:
        kwargs["q0"] = np.zeros(9)
    with pytest.raises(cs.InputError, match=errmsg):
        st.simulate(**kwargs)
    assert issubclass(cs.InputError, ValueError) and issubclass(cs.InputError, cs.CablestationError)


def test_compare_checks_its_inputs_too(fig3):
    with pytest.raises(cs.InputError, match="rtol: must be a number"):
        cs.Station(fig3).compare("case1", rtol=-1.0)
    with pytest.raises(cs.CaseError, match="unknown scenario 'nope'"):
        cs.Station(fig3).compare("nope")


def test_scenario_refuses_bad_fields_naming_each():
    with pytest.raises(cs.CaseError) as info:
        cs.Scenario(dq=[np.nan] * 9, rates="x")
    assert info.value.problems == ["dq: all entries must be finite, got [" + ", ".join(["nan"] * 9) + "]",
                                   "rates: expected numbers of shape (9,), got 'x'"]
    with pytest.raises(cs.CaseError, match=r"rates: wrong shape; expected \(9,\) instead of \(8,\)"):
        cs.Scenario(dq=np.zeros(9), rates=np.zeros(8))
    with pytest.raises(cs.CaseError, match="t_end: must be a time > 0 s, got -1.0"):
        cs.Scenario(dq=np.zeros(9), rates=np.zeros(9), t_end=-1.0)
    with pytest.raises(cs.CaseError, match="separation: must be a length > 0 m"):
        cs.Scenario(dq=np.zeros(9), rates=np.zeros(9), separation=0.0)


def test_frozen_means_frozen(fig3):
    st = cs.Station(fig3)
    e = st.equilibrium
    arrays = [fig3.body1.inertia, fig3.body2.inertia, fig3.a, fig3.l0, fig3.damping, e.p, e.A, e.B, e.tensions,
              fig3.scenario("case1").dq, fig3.scenario("case1").rates]
    for arr in arrays:
        with pytest.raises(ValueError, match="read-only"):
            arr[(0,) * arr.ndim] = -1.0
    mine = np.diag([4e5, 1.7e6, 1.9e6])
    body = cs.Body(1000.0, mine)
    mine[0, 0] = 1.0                                  # the caller's array is copied, not frozen
    assert body.inertia[0, 0] == 4e5 and mine.flags.writeable


def test_to_dataframe_without_pandas_says_so(fig3, monkeypatch):
    r = cs.Station(fig3).simulate("case1", t_end=1.0)
    monkeypatch.setitem(__import__("sys").modules, "pandas", None)
    with pytest.raises(cs.InputError, match=r"to_dataframe: needs pandas \(pip install pandas\)"):
        r.to_dataframe()
    assert r.to_csv().count("\n") == 12                # to_csv needs nothing


def test_a_failed_equilibrium_says_where_it_stopped_and_why():
    # design25 of the self-stressed corpus (tests/test_design_space.py's strict xfail): 11
    # parallel two-sided rods whose lengths differ by 1.8 %, at a strain m Omega^2 / sum k of 3.4e-9.
    from design_corpus import corpus
    case = corpus(26, seed=7, self_stressed=True)[25]
    with pytest.raises(cs.ConvergenceError) as info:
        cs.Station(case).modes()
    msg = str(info.value)
    number = r"([0-9.e+-]+)"
    best = float(re.search(rf"best scaled residual {number} at the design's spin rate", msg).group(1))
    stop = float(re.search(rf"continuation stopped at spin rate {number} rad/s", msg).group(1))
    # Not the best of all stages (the continuation's own solves reach round-off at faster spin):
    # the design itself was never solved, so its best is above the tolerance.
    assert best > eqm.DEFAULT_TOL and min(r for _, r in info.value.history) < eqm.DEFAULT_TOL
    fast = np.sqrt(eqm.CONTINUATION_STRAIN * case.k.sum() / case.m)       # where the continuation starts
    assert abs(case.Omega) < stop < fast
    assert "two-sided" in msg and "1.8 %" in msg and "prestress" in msg and "tension_only" in msg
    assert "--" not in msg                                                 # no command-line flags
