import copy
import tomllib
from importlib import resources

import numpy as np
import pytest
from numpy.testing import assert_allclose

from cablestation import CaseError
from cablestation.caseio import case_from_dict, load_case

FIG3_TEXT = resources.files("cablestation.cases").joinpath("fig3.toml").read_text()
FIG3 = tomllib.loads(FIG3_TEXT)


def modified(**changes):
    """fig3's TOML data with dotted-path changes; value None deletes the key."""
    data = copy.deepcopy(FIG3)
    for path, value in changes.items():
        *parents, last = path.split("__")
        node = data
        for p in parents:
            node = node[int(p)] if p.isdigit() else node[p]
        if value is None:
            del node[last]
        else:
            node[int(last) if last.isdigit() else last] = value
    return data


def test_fig3_converts_the_papers_units_exactly(fig3):
    # Exact definitions: 1 lb = 0.45359237 kg, 1 ft = 0.3048 m, 1 lbf = 1 lb x 9.80665 m/s^2,
    # 1 slug = 1 lbf s^2/ft.
    lbf = 0.45359237 * 9.80665
    slug = lbf / 0.3048
    assert fig3.body1.mass == pytest.approx(140000 * 0.45359237, rel=1e-15)
    assert_allclose(np.diag(fig3.body1.inertia), np.array([4e5, 1.7e6, 1.9e6]) * slug * 0.3048**2, rtol=1e-15)
    assert_allclose(fig3.AE, 50000 * lbf, rtol=1e-15)
    assert_allclose(fig3.l0, 118 * 0.3048, rtol=1e-15)
    assert fig3.Omega == pytest.approx(np.radians(6.0), rel=1e-15)
    assert fig3.N == 4
    s1 = fig3.scenario("case1")
    assert s1.separation == pytest.approx(190.95 * 0.3048, rel=1e-15)
    assert_allclose(s1.rates, np.radians([0.1, 0.1, 0.1, 0, 0, 0, -0.1, -0.1, -0.1]), rtol=1e-15)
    assert fig3.scenario("case2").separation == pytest.approx(188 * 0.3048, rel=1e-15)


BAD = [
    ({"body1__mass": None}, "body1.mass: missing"),
    ({"body1__colour": "red"}, "body1.colour: unknown key"),
    ({"spin": 1.0}, "spin: unknown key"),
    ({"body2__inertia": [[1, 0], [0, 1]]}, r"body2.inertia: wrong shape; expected \(3, 3\)"),
    ({"cable__0__a": [1.0, 2.0]}, r"cable\[1\].a: wrong shape; expected \(3,\) instead of \(2,\)"),
    ({"body1__mass": float("nan")}, "body1.mass: all entries must be finite"),
    ({"cable__1__AE": float("inf")}, r"cable.AE: all entries must be finite"),
    ({"body1__mass": -5.0}, "body1.mass: must be > 0"),
    ({"body2__inertia": [[4e5, 1e4, 0], [0, 1.7e6, 0], [0, 0, 1.9e6]]}, "body2.inertia: must be symmetric"),
    ({"body1__inertia": [[-4e5, 0, 0], [0, 1.7e6, 0], [0, 0, 1.9e6]]}, "body1.inertia: must be positive definite"),
    ({"body1__inertia": [[1e5, 0, 0], [0, 1e5, 0], [0, 0, 1.9e6]]}, "body1.inertia: .*triangle inequality"),
    ({"cable__2__AE": 0.0}, r"cable\[3\].AE: must be > 0"),
    ({"cable__3__l0": -1.0}, r"cable\[4\].l0: must be > 0"),
    ({"units__length": "furlong_of_doom"}, "units.length: unknown unit 'furlong_of_doom'"),
    ({"units__mass": "ft"}, "units.mass: 'ft' is not a unit of mass"),
    ({"units__inertia": "kg*m"}, "units.inertia: 'kg\\*m' is not a unit of inertia"),
    ({"scenario__case1__rates": [0.1, 0.2]}, r"scenario.case1.rates: wrong shape"),
    ({"scenario__case1__t_end": -3.0}, "scenario.case1.t_end: must be a finite time > 0"),
    ({"spin_rate": "fast"}, "spin_rate: expected a number"),
]


@pytest.mark.parametrize("changes, errmsg", BAD)
def test_bad_input_is_rejected_with_field_and_reason(changes, errmsg):
    with pytest.raises(CaseError, match=errmsg):
        case_from_dict(modified(**changes), "bad.toml")


def test_zero_length_cable():
    data = modified()
    data["cable"] = [{"a": [0.0, 0.0, 0.0], "b": [0.0, 0.0, 0.0], "AE": 1e4, "l0": 10.0},
                     {"a": [10.0, 0.0, 0.0], "b": [-10.0, 0.0, 0.0], "AE": 1e4, "l0": 10.0}]
    with pytest.raises(CaseError, match=r"cable\[2\]: zero length at the unstretched configuration"):
        case_from_dict(data, "bad.toml")


def test_all_problems_are_collected_at_once():
    # Syntax-level and value-level problems together, values quoted as written (file units).
    data = modified(body1__mass=-140000.0, cable__0__l0=0.0, units__force="kilopondz", extra=1, spin_rate=None)
    data["body2"]["intertia"] = data["body2"].pop("inertia")
    with pytest.raises(CaseError) as info:
        case_from_dict(data, "bad.toml")
    msg = str(info.value)
    assert msg.startswith("bad.toml: ")
    for part in ("units.force: unknown unit 'kilopondz'", "extra: unknown key",
                 "body2.intertia: unknown key (did you mean 'inertia'?", "spin_rate: missing",
                 "body1.mass: must be > 0, got -140000.0", "cable[1].l0: must be > 0, got 0.0"):
        assert part in msg, part
    assert "nan" not in msg and "body2.inertia: missing" not in msg     # the typo is reported once


def test_a_typo_gives_one_message_per_key():
    data = modified()
    for cable in data["cable"][:3]:
        cable["lo"] = cable.pop("l0")
    with pytest.raises(CaseError) as info:
        case_from_dict(data, "typo.toml")
    allowed = "AE, a, b, damping, l0, mass, segments"
    assert info.value.problems == [f"cable[{i}].lo: unknown key (did you mean 'l0'? allowed: {allowed})"
                                   for i in (1, 2, 3)]


def test_errors_name_the_file(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(FIG3_TEXT.replace("mass = 140000.0", "mass = 0.0", 1))
    with pytest.raises(CaseError, match=r"mine.toml: body1.mass: must be > 0, got 0.0"):
        load_case(str(path))
    path.write_text("name = [unclosed")
    with pytest.raises(CaseError, match="mine.toml: not valid TOML"):
        load_case(str(path))
    with pytest.raises(CaseError, match="cannot read case"):
        load_case(str(tmp_path / "missing.toml"))


def test_unknown_scenario_names_the_known_ones(fig3):
    with pytest.raises(CaseError, match=r"unknown scenario 'case3' \(known: case1, case2, cut1, deploy\)"):
        fig3.scenario("case3")


def test_si_defaults_and_damping_units():
    data = modified(units=None)
    data["units"] = {"length": "ft", "force": "lbf", "time": "min"}
    data["cable"][0]["damping"] = 60.0          # lbf per (ft/min)
    case = case_from_dict(data, "x.toml")
    assert case.body1.mass == 140000.0           # kg: mass defaults to SI
    assert case.damping[0] == pytest.approx(60.0 * 0.45359237 * 9.80665 / (0.3048 / 60.0), rel=1e-15)
    assert case.damping[1] == 0.0
    assert case.Omega == pytest.approx(6.0 / 60.0, rel=1e-15)   # rad/min -> rad/s


def test_units_load_without_a_writable_cache_folder(tmp_path):
    # pint's definitions cache lives in the user's cache folder; without one pint parses anew.
    import os
    import subprocess
    import sys
    (tmp_path / "a_file").write_text("")
    env = {**os.environ, "XDG_CACHE_HOME": str(tmp_path / "a_file" / "cache")}
    run = subprocess.run([sys.executable, "-c", "from cablestation.caseio import load_case; "
                          "print(load_case('fig3').l0[0])"], capture_output=True, text=True, env=env)
    assert run.returncode == 0 and float(run.stdout) == pytest.approx(118 * 0.3048, rel=1e-15), run.stderr
