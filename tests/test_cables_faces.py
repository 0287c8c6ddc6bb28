"""Heavy cables (issue 21) through the library's faces: case files, the case report, linear
responses, studies and sweep points (docs/cables.md)."""

import copy
import tomllib
from importlib import resources
from pathlib import Path

import numpy as np
import pytest

from cablestation import CaseError, linear, report
from cablestation import equilibrium as eqm
from cablestation.caseio import case_from_dict, load_case
from cablestation.cli import main

FIG3 = tomllib.loads(resources.files("cablestation.cases").joinpath("fig3.toml").read_text())
EXAMPLE = Path(__file__).parents[1] / "examples" / "fig3_heavy.toml"
LB = 0.45359237            # kg, exact (the international pound, 1959)
SLUG_FT2 = LB * 9.80665 / 0.3048 * 0.3048**2      # kg m², exact: 1 slug = 1 lbf s²/ft


def with_cables(**per_cable):
    """fig3's TOML data with the given keys set on cable 2 (key: value)."""
    data = copy.deepcopy(FIG3)
    data["cable"][1].update(per_cable)
    return data


def run_cli(capsys, *argv):
    code = main([str(a) for a in argv])
    out = capsys.readouterr()
    return code, out.out, out.err


# ---------------------------------------------------------------- case files
def test_cable_mass_is_read_in_the_files_mass_unit_exactly():
    case = case_from_dict(with_cables(mass=200.0, segments=10))
    # fig3 declares mass = "lb"; pint's factor is the exact one to the last bit or two
    assert case.cable_mass[1] == pytest.approx(200.0 * LB, rel=1e-15)
    assert case.cable_mass[[0, 2, 3]].tolist() == [0.0, 0.0, 0.0]
    assert case.segments.tolist() == [1, 10, 1, 1] and case.segments.dtype.kind == "i"
    assert case.heavy and case.declared.body1.mass == pytest.approx(140000 * LB, rel=1e-15)
    # the end halves, 200 lb / (2 * 10) = 10 lb, go into each body
    assert case.body1.mass == pytest.approx((140000 + 10) * LB, rel=1e-15)


@pytest.mark.parametrize("value, message", [
    ({"segments": 2.5}, "cable[2].segments: must be a whole number from 1 to 1000, got 2.5"),
    ({"segments": 0}, "cable[2].segments: must be a whole number from 1 to 1000, got 0"),
    ({"segments": 1001}, "cable[2].segments: must be a whole number from 1 to 1000, got 1001"),
    ({"segments": "ten"}, "cable[2].segments: expected a number, got 'ten'"),
    ({"segments": True}, "cable[2].segments: expected a number, got True"),
    ({"segments": float("inf")}, "cable[2].segments: must be finite, got inf"),
    ({"mass": -1.0}, "cable[2].mass: must be >= 0, got -1.0"),
    ({"mass": float("nan")}, "cable[2].mass: must be finite, got nan"),
    ({"mass": [1.0]}, "cable[2].mass: expected a number, got [1.0]"),
])
def test_bad_mass_or_segments_is_one_message_naming_the_field(value, message):
    with pytest.raises(CaseError) as info:
        case_from_dict(with_cables(**value), "bad.toml")
    assert info.value.problems == [message]


def test_the_cli_reports_a_bad_segments_in_one_line_without_traceback(capsys, tmp_path):
    path = tmp_path / "bad.toml"
    path.write_text(EXAMPLE.read_text().replace("segments = 10", "segments = 0.5", 1))
    code, out, err = run_cli(capsys, "case", path)
    assert code == 2 and out == ""
    assert err == (f"cablestation: error: {path}: cable[1].segments: must be a whole number from 1 to 1000, "
                   "got 0.5\n")


def test_massless_cables_are_todays_model_bit_for_bit():
    """mass = 0 (with any segments) or no mass key: the same equilibrium and M, C, K, bit for bit."""
    absent = case_from_dict(copy.deepcopy(FIG3))
    zero = copy.deepcopy(FIG3)
    for table in zero["cable"]:
        table.update(mass=0.0, segments=20)
    zero = case_from_dict(zero)
    assert not zero.heavy and zero.declared is None
    e0, e1 = eqm.solve(absent), eqm.solve(zero)
    assert e1.nodes is None
    for name in ("p", "A", "B", "tensions", "lengths"):
        assert np.array_equal(getattr(e0, name), getattr(e1, name)), name
    l0, l1 = linear.linearize(absent, e0), linear.linearize(zero, e1)
    for name in ("M", "C", "K", "B_u", "B_l"):
        assert np.array_equal(getattr(l0, name), getattr(l1, name)), name
    assert l1.dim == 9


# ---------------------------------------------------------------- the case report
def test_the_report_shows_the_declared_and_the_lumped_bodies(capsys):
    code, out, _ = run_cli(capsys, "case", EXAMPLE)
    assert code == 0
    declared, lumped = out.split("lumped bodies")
    # declared: the file's numbers
    assert f"body1.mass    {140000 * LB:.6g} kg (140000 lb)" in declared
    assert f"a [{35 * 0.3048:.6g}, 3.048, 3.048] m ([35, 10, 10] ft)" in declared
    assert declared.count(f"mass {200 * LB:.6g} kg (200 lb); segments 10 (9 nodes of {20 * LB:.6g} kg (20 lb), "
                          f"{10 * LB:.6g} kg (10 lb) lumped into each body)") == 4
    # lumped, by hand: 4 cables x 10 lb at x = 35 ft (body 1) move its centre by
    # 4 * 10 * 35 / 140040 ft along x; Ixx gains 4 x 10 lb at 200 ft² from the x axis.
    c = 4 * 10 * 35 / 140040
    assert f"body1.mass    {140040 * LB:.6g} kg (140040 lb)" in lumped
    assert f"body1.centre  [{c * 0.3048:.6g}, 0, 0] m ([{c:.6g}, 0, 0] ft)" in lumped
    assert f"body2.centre  [{-c * 0.3048:.6g}, 0, 0] m ([{-c:.6g}, 0, 0] ft)" in lumped
    ixx = 4e5 + 4 * 10 * LB * 200 * 0.3048**2 / SLUG_FT2
    assert f"body1.inertia row 1  [{ixx * SLUG_FT2:.6g}, 0, 0] kg*m**2 ([{ixx:.6g}, 0, 0] slug*ft**2)" in lumped
    assert f"cable[1]  a [{(35 - c) * 0.3048:.6g}, 3.048, 3.048] m ([{35 - c:.6g}, 10, 10] ft)" in lumped


def test_a_massless_report_says_massless_and_has_no_lumped_bodies(fig3):
    lines = report.case_lines(fig3)
    assert sum("mass 0 kg (0 lb); segments 1 (massless)" in line for line in lines) == 4
    assert not any("lumped" in line for line in lines)


def test_the_equilibrium_command_gives_both_ends_and_the_deflection(capsys):
    code, out, _ = run_cli(capsys, "equilibrium", EXAMPLE)
    assert code == 0
    case = load_case(EXAMPLE)
    e = eqm.solve(case)
    d = eqm.deflections(case, e)
    assert d.min() > 0
    line = (f"cable 1 tension {report.quantity(e.tensions[0], 'force', case)} at body 1, "
            f"{report.quantity(e.tensions_b[0], 'force', case)} at body 2; largest distance of a node from the "
            f"chord {report.quantity(d[0], 'length', case)}")
    assert line in out
