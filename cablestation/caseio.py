"""Case files (TOML): read, check every field, convert the declared units exactly to SI.

This is the one place where units are converted. Unit names are parsed by pint; the bundled
cases live in ``cablestation/cases/*.toml`` and load by name.
"""

import tomllib
from importlib import resources
from pathlib import Path

import numpy as np

from .case import Body, Case, Scenario
from .errors import CaseError

# Each unit key, its SI default and the dimensionality it must have.
UNIT_KEYS = {
    "length": ("m", "[length]"),
    "mass": ("kg", "[mass]"),
    "inertia": ("kg*m**2", "[mass]*[length]**2"),
    "force": ("N", "[force]"),
    "angle": ("rad", ""),
    "time": ("s", "[time]"),
}
TOP_KEYS = {"name", "description", "tension_only", "spin_rate", "units", "body1", "body2", "cable", "scenario"}
BODY_KEYS = {"mass", "inertia"}
CABLE_KEYS = {"a", "b", "AE", "l0", "damping"}
SCENARIO_KEYS = {"description", "separation", "rates", "dq", "t_end"}

_ureg = None


def _registry():
    global _ureg
    if _ureg is None:
        import pint
        _ureg = pint.UnitRegistry()
    return _ureg


def bundled_cases():
    """Names of the cases shipped with the package."""
    return sorted(p.name[:-5] for p in resources.files("cablestation.cases").iterdir() if p.name.endswith(".toml"))


def load_case(name_or_path):
    """Load a case from a bundled name (e.g. ``"fig3"``) or a TOML file path.

    Raises CaseError naming the file, each bad field and the reason, all problems at once.
    """
    path = Path(name_or_path)
    if not path.suffix and name_or_path in bundled_cases():
        text = resources.files("cablestation.cases").joinpath(f"{name_or_path}.toml").read_text()
        source = f"{name_or_path} (bundled)"
    else:
        try:
            text = path.read_text()
        except OSError as exc:
            known = ", ".join(bundled_cases())
            raise CaseError([f"cannot read case: {exc.strerror} (bundled cases: {known})"], str(path)) from None
        source = str(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseError([f"not valid TOML: {exc}"], source) from None
    return case_from_dict(data, source)


def case_from_dict(data, source="case"):
    """Build a Case from the parsed TOML structure; see :func:`load_case`."""
    problems = []
    _unknown(problems, "", data, TOP_KEYS)
    factor = _unit_factors(problems, data.get("units", {}))

    def number(where, value, unit):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            problems.append(f"{where}: expected a number, got {value!r}")
            return np.nan
        return float(value) * factor.get(unit, np.nan)

    def array(where, value, shape, unit):
        try:
            arr = np.array(value, dtype=float)
            if isinstance(value, str) or any(isinstance(v, bool) for v in np.ravel(np.array(value, dtype=object))):
                raise ValueError
        except (TypeError, ValueError):
            problems.append(f"{where}: expected numbers of shape {shape}, got {value!r}")
            return np.full(shape, np.nan)
        if arr.shape != shape:
            problems.append(f"{where}: wrong shape; expected {shape} instead of {arr.shape}")
            return np.full(shape, np.nan)
        return arr * factor.get(unit, np.nan)

    def required(table, key, where):
        if key not in table:
            problems.append(f"{where}{key}: missing")
            return None
        return table[key]

    name = data.get("name", Path(source).stem)
    bodies = []
    for key in ("body1", "body2"):
        table = data.get(key)
        if not isinstance(table, dict):
            problems.append(f"{key}: missing table [{key}]")
            bodies.append(None)
            continue
        _unknown(problems, f"{key}.", table, BODY_KEYS)
        mass = required(table, "mass", f"{key}.")
        inertia = required(table, "inertia", f"{key}.")
        bodies.append(Body(mass=number(f"{key}.mass", mass, "mass") if mass is not None else np.nan,
                           inertia=array(f"{key}.inertia", inertia, (3, 3), "inertia")
                           if inertia is not None else np.full((3, 3), np.nan)))
    cable_list = data.get("cable")
    if not isinstance(cable_list, list) or not cable_list:
        problems.append("cable: at least one [[cable]] table is needed")
        cable_list = []
    a, b, AE, l0, damping = [], [], [], [], []
    for i, cab in enumerate(cable_list, start=1):
        where = f"cable[{i}]."
        if not isinstance(cab, dict):
            problems.append(f"cable[{i}]: expected a table")
            continue
        _unknown(problems, where, cab, CABLE_KEYS)
        for store, key, shape, unit in ((a, "a", (3,), "length"), (b, "b", (3,), "length"),
                                        (AE, "AE", (), "force"), (l0, "l0", (), "length")):
            value = required(cab, key, where)
            store.append(array(where + key, value, shape, unit) if value is not None else np.full(shape, np.nan))
        damping.append(number(where + "damping", cab.get("damping", 0.0), "force") / factor["velocity"]
                       if "velocity" in factor else np.nan)
    Omega = number("spin_rate", required(data, "spin_rate", ""), "rate") if "spin_rate" in data else np.nan
    tension_only = data.get("tension_only", True)
    if not isinstance(tension_only, bool):
        problems.append(f"tension_only: expected true or false, got {tension_only!r}")
    scenarios = {}
    scen_tables = data.get("scenario", {})
    if not isinstance(scen_tables, dict):
        problems.append("scenario: expected tables [scenario.NAME]")
        scen_tables = {}
    for sname, table in scen_tables.items():
        where = f"scenario.{sname}."
        if not isinstance(table, dict):
            problems.append(f"scenario.{sname}: expected a table")
            continue
        _unknown(problems, where, table, SCENARIO_KEYS)
        per_q = np.array([factor.get("angle", np.nan)] * 3 + [factor.get("length", np.nan)] * 3
                         + [factor.get("angle", np.nan)] * 3)
        rates = array(where + "rates", table.get("rates", [0.0] * 9), (9,), "one") * per_q / factor.get("time", np.nan)
        dq = array(where + "dq", table.get("dq", [0.0] * 9), (9,), "one") * per_q
        sep = table.get("separation")
        sep = number(where + "separation", sep, "length") if sep is not None else None
        t_end = number(where + "t_end", table.get("t_end", 300.0), "time")
        for label, arr in (("rates", rates), ("dq", dq)):
            if problems == [] and not np.all(np.isfinite(arr)):
                problems.append(f"{where}{label}: all entries must be finite")
        if sep is not None and not (np.isfinite(sep) and sep > 0):
            problems.append(f"{where}separation: must be a finite length > 0, got {sep}")
        if not (np.isfinite(t_end) and t_end > 0):
            problems.append(f"{where}t_end: must be a finite time > 0, got {t_end}")
        scenarios[sname] = Scenario(dq=dq, rates=rates, separation=sep, t_end=t_end,
                                    description=str(table.get("description", "")))
    if problems:
        raise CaseError(problems, source)
    try:
        return Case(name=str(name), body1=bodies[0], body2=bodies[1], a=np.array(a), b=np.array(b),
                    AE=np.array(AE), l0=np.array(l0), damping=np.array(damping), Omega=Omega,
                    tension_only=tension_only, scenarios=scenarios,
                    description=str(data.get("description", "")))
    except CaseError as exc:
        raise CaseError(exc.problems, source) from None


def _unknown(problems, where, table, allowed):
    for key in table:
        if key not in allowed:
            problems.append(f"{where}{key}: unknown key (allowed: {', '.join(sorted(allowed))})")


def _unit_factors(problems, units):
    """Exact SI factors of the declared units, plus the derived ones the fields need."""
    if not isinstance(units, dict):
        problems.append("units: expected a table [units]")
        units = {}
    _unknown(problems, "units.", units, set(UNIT_KEYS))
    ureg = _registry()
    factor = {"one": 1.0}
    for key, (default, dim) in UNIT_KEYS.items():
        text = units.get(key, default)
        if not isinstance(text, str):
            problems.append(f"units.{key}: expected a unit name, got {text!r}")
            continue
        try:
            q = ureg.Quantity(1.0, text)
        except Exception as exc:  # pint raises several unrelated types for bad names
            problems.append(f"units.{key}: unknown unit {text!r} ({type(exc).__name__})")
            continue
        if q.dimensionality != ureg.Quantity(1.0, UNIT_KEYS[key][0]).dimensionality:
            problems.append(f"units.{key}: {text!r} is not a unit of {key} (its dimension is "
                            f"{q.dimensionality}, expected {dim or 'dimensionless angle'})")
            continue
        factor[key] = float(q.to_base_units().magnitude) if key != "angle" else float(q.to("rad").magnitude)
    if "angle" in factor and "time" in factor:
        factor["rate"] = factor["angle"] / factor["time"]
    if "length" in factor and "time" in factor:
        factor["velocity"] = factor["length"] / factor["time"]
    return factor
