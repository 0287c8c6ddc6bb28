"""Case files (TOML): read, check every field, convert the declared units exactly to SI.

This is the one place where units are converted. Unit names are parsed by pint, which is
imported only when a file declares a unit other than SI whose factor is not yet in the unit
cache (importing pint takes longer than the rest of a short command): each factor pint gives is
kept in ``units-<hash>.json`` in the user's cache folder (:func:`cablestation.defaults.cache_dir`),
keyed by the hash of pint's own definition files, so a pint with other definitions starts a new
cache. The bundled cases live in
``cablestation/cases/*.toml`` and load by name.
"""

import difflib
import hashlib
import importlib.util
import json
import os
import re
import tomllib
from importlib import resources
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from .case import Body, Case, Cut, Orbit, Scenario, Winch, input_problems, validate
from .cases import bundled_cases
from .defaults import T_END, cache_dir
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
TOP_KEYS = {"name", "description", "tension_only", "spin_rate", "units", "body1", "body2", "cable", "scenario",
            "orbit"}
BODY_KEYS = {"mass", "inertia"}
CABLE_KEYS = {"a", "b", "AE", "l0", "damping", "mass", "segments"}
SCENARIO_KEYS = {"description", "separation", "rates", "dq", "t_end", "winch", "cut", "orbit"}
ORBIT_KEYS = {"rate", "tilt", "anomaly"}
WINCH_KEYS = {"cable", "t", "l0"}
CUT_KEYS = {"cable", "t"}

_ureg = None


def _registry():
    global _ureg
    if _ureg is None:
        import pint
        try:
            # pint's own cache of its parsed definitions (in the user's cache folder) spares it
            # parsing them in every process; without a writable cache folder, parse.
            _ureg = pint.UnitRegistry(cache_folder=":auto:")
        except OSError:
            _ureg = pint.UnitRegistry()
    return _ureg


_unit_cache = None      # (path or None, {"key:unit": SI factor})


def _cache():
    """The unit cache of this pint installation: (its file, or None without pint, {key: factor})."""
    global _unit_cache
    if _unit_cache is None:
        spec = importlib.util.find_spec("pint")
        path, table = None, {}
        if spec is not None and spec.origin:
            digest = hashlib.sha256()
            folder = Path(spec.origin).parent
            for name in ("__init__.py", "default_en.txt", "constants_en.txt"):
                try:
                    digest.update((folder / name).read_bytes())
                except OSError:
                    digest.update(name.encode())
            path = cache_dir() / f"units-{digest.hexdigest()[:16]}.json"
            try:
                table = json.loads(path.read_text())
            except (OSError, ValueError):
                table = {}           # none yet (or unreadable): pint computes, and we write it
        _unit_cache = (path, table)
    return _unit_cache


def _remember(entry, value):
    """Add a factor pint gave to the unit cache. A cache that cannot be written (no writable
    cache folder) only costs the next process pint's import, so failing to write is not an error."""
    path, table = _cache()
    table[entry] = value
    if path is None:
        return
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps(table, indent=0, sort_keys=True))
        os.replace(tmp, path)          # atomic: a concurrent process reads the old file or the new
    except OSError:
        pass


def load_case(name_or_path: "str | Path") -> Case:
    """Load a case from a bundled name (e.g. ``"fig3"``) or a TOML file path.

    Parameters
    ----------
    name_or_path : str or pathlib.Path
        A name from :func:`bundled_cases`, or the path of a TOML case file (see
        docs/case-files.md).

    Returns
    -------
    Case
        The validated case, converted exactly to SI.

    Raises
    ------
    CaseError
        Naming the file, each bad field and the reason, all problems at once.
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


def case_from_dict(data: dict, source: str = "case") -> Case:
    """Build a Case from the parsed TOML structure; see :func:`load_case`.

    Values are checked as written (in the file's units, so messages quote them so) and then
    converted to SI; every problem found is reported at once.

    Parameters
    ----------
    data : dict
        The TOML document as ``tomllib`` parses it.
    source : str
        What to call the data in messages (the file name).

    Returns
    -------
    Case

    Raises
    ------
    CaseError
        Every problem at once, each naming the field and quoting the value as written.
    """
    problems = []
    typos = set()                       # "where.key" of required keys for which a typo was reported
    _unknown(problems, "", data, TOP_KEYS, typos)
    factor = unit_factors(problems, data.get("units", {}))

    def number(where, value):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            problems.append(f"{where}: expected a number, got {value!r}")
            return np.nan
        return float(value)

    def array(where, value, shape):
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
        return arr

    def required(table, key, where, shape=()):
        if key not in table:
            if where + key not in typos:
                problems.append(f"{where}{key}: missing")
            return np.full(shape, np.nan) if shape else np.nan
        return array(where + key, table[key], shape) if shape else number(where + key, table[key])

    name = data.get("name", Path(source).stem)
    bodies = []
    for key in ("body1", "body2"):
        table = data.get(key)
        if not isinstance(table, dict):
            problems.append(f"{key}: missing table [{key}]")
            table = {}
        _unknown(problems, f"{key}.", table, BODY_KEYS, typos)
        bodies.append((required(table, "mass", f"{key}."), required(table, "inertia", f"{key}.", (3, 3))))
    cable_list = data.get("cable")
    if not isinstance(cable_list, list) or not cable_list:
        problems.append("cable: at least one [[cable]] table is needed")
        cable_list = []
    cab = {"a": [], "b": [], "AE": [], "l0": [], "damping": [], "cable_mass": [], "segments": []}
    for i, table in enumerate(cable_list, start=1):
        where = f"cable[{i}]."
        if not isinstance(table, dict):
            problems.append(f"cable[{i}]: expected a table")
            table = {}
        _unknown(problems, where, table, CABLE_KEYS, typos)
        for key, shape in (("a", (3,)), ("b", (3,)), ("AE", ()), ("l0", ())):
            cab[key].append(required(table, key, where, shape))
        for key, field, default in (("damping", "damping", 0.0), ("mass", "cable_mass", 0.0),
                                    ("segments", "segments", 1)):
            value = number(where + key, table.get(key, default))
            if not np.isfinite(value) and where + key not in " ".join(problems):
                problems.append(f"{where}{key}: must be finite, got {value}")
            cab[field].append(value)
    Omega = required(data, "spin_rate", "")
    tension_only = data.get("tension_only", True)
    if not isinstance(tension_only, bool):
        problems.append(f"tension_only: expected true or false, got {tension_only!r}")
    raw_scenarios = {}
    scen_tables = data.get("scenario", {})
    if not isinstance(scen_tables, dict):
        problems.append("scenario: expected tables [scenario.NAME]")
        scen_tables = {}
    for sname, table in scen_tables.items():
        where = f"scenario.{sname}."
        if not isinstance(table, dict):
            problems.append(f"scenario.{sname}: expected a table")
            continue
        _unknown(problems, where, table, SCENARIO_KEYS, typos)
        sc = {k: array(where + k, table.get(k, [0.0] * 9), (9,)) for k in ("rates", "dq")}
        sc["separation"] = number(where + "separation", table["separation"]) if "separation" in table else None
        sc["t_end"] = number(where + "t_end", table.get("t_end", T_END))
        for label in ("rates", "dq"):
            if not np.all(np.isfinite(sc[label])) and f"{where}{label}" not in " ".join(problems):
                problems.append(f"{where}{label}: all entries must be finite")
        if sc["separation"] is not None and not sc["separation"] > 0:
            problems.append(f"{where}separation: must be a finite length > 0, got {sc['separation']}")
        if not (np.isfinite(sc["t_end"]) and sc["t_end"] > 0):
            problems.append(f"{where}t_end: must be a finite time > 0, got {sc['t_end']}")
        sc["description"] = str(table.get("description", ""))
        sc["winch"], sc["cut"] = _inputs(problems, where, table, number, len(cable_list), typos)
        sc["orbit"] = _orbit(problems, where, table, typos)
        raw_scenarios[sname] = sc
    orbit = _orbit(problems, "", data, typos)
    # The physical checks (signs, symmetry, definiteness, triangle inequality, zero lengths)
    # do not change under positive unit factors: run them on the values as written.
    raw = SimpleNamespace(body1=Body(*bodies[0]), body2=Body(*bodies[1]), Omega=Omega,
                          **{k: np.array(v, dtype=float) for k, v in cab.items()})
    # Fields already reported (missing, mistyped, malformed) hold NaN placeholders: leave out
    # what validate() says about them, under either of its names (cable[2].l0 or cable.l0).
    def field_of(text):
        return re.sub(r"\[\d+\]", "", text.split(":")[0])

    reported = {field_of(p) for p in problems} | {field_of(k) for k in typos}
    problems += [p for p in validate(raw) if field_of(p) not in reported and "finite, got nan" not in p]
    if problems:
        raise CaseError(problems, source)

    def si(x, unit):
        return x * factor[unit]

    per_q = np.array([factor["angle"]] * 3 + [factor["length"]] * 3 + [factor["angle"]] * 3)

    def orbit_si(o):
        return None if o is None else Orbit(si(o["rate"], "rate"), si(o["tilt"], "angle"), si(o["anomaly"], "angle"))

    scenarios = {
        n: Scenario(dq=sc["dq"] * per_q, rates=sc["rates"] * per_q / factor["time"],
                    separation=None if sc["separation"] is None else si(sc["separation"], "length"),
                    t_end=si(sc["t_end"], "time"), description=sc["description"],
                    winch=[Winch(w.cable, si(w.t, "time"), si(w.l0, "length")) for w in sc["winch"]],
                    cut=[Cut(c.cable, si(c.t, "time")) for c in sc["cut"]], orbit=orbit_si(sc["orbit"]))
        for n, sc in raw_scenarios.items()}
    try:
        return Case(name=str(name), body1=Body(si(bodies[0][0], "mass"), si(bodies[0][1], "inertia")),
                    body2=Body(si(bodies[1][0], "mass"), si(bodies[1][1], "inertia")),
                    a=si(raw.a, "length"), b=si(raw.b, "length"), AE=si(raw.AE, "force"), l0=si(raw.l0, "length"),
                    damping=si(raw.damping, "damping"), Omega=si(Omega, "rate"),
                    cable_mass=si(raw.cable_mass, "mass"), segments=raw.segments,
                    tension_only=tension_only, scenarios=scenarios, description=str(data.get("description", "")),
                    units={k: (v, factor[k]) for k, v in data.get("units", {}).items() if k in UNIT_KEYS},
                    orbit=orbit_si(orbit))
    except CaseError as exc:
        raise CaseError(exc.problems, source) from None


def _inputs(problems, where, table, number, N, typos):
    """The winch schedules and cuts of a scenario table, as written (file units), checked."""
    winch, cut = [], []
    for key, keys, out in (("winch", WINCH_KEYS, winch), ("cut", CUT_KEYS, cut)):
        entries = table.get(key, [])
        if not isinstance(entries, list):
            problems.append(f"{where}{key}: expected a list of tables, e.g. {key} = [{{ cable = 1, t = ... }}]")
            continue
        for j, entry in enumerate(entries, start=1):
            at = f"{where}{key}[{j}]."
            if not isinstance(entry, dict):
                problems.append(f"{where}{key}[{j}]: expected a table {{ {', '.join(sorted(keys))} }}")
                continue
            _unknown(problems, at, entry, keys, typos)
            missing = [k for k in sorted(keys) if k not in entry and at + k not in typos]
            problems += [f"{at}{k}: missing" for k in missing]
            if any(k not in entry for k in keys):
                continue
            cable = entry["cable"]
            if key == "cut":
                out.append(Cut(cable, number(at + "t", entry["t"])))
                continue
            lists = []
            for k in ("t", "l0"):
                v = entry[k]
                if not isinstance(v, list) or not all(isinstance(x, (int, float)) and not isinstance(x, bool)
                                                       for x in v):
                    problems.append(f"{at}{k}: expected a list of numbers, got {v!r}")
                    v = None
                lists.append(v)
            if None not in lists:
                out.append(Winch(cable, np.array(lists[0], float), np.array(lists[1], float)))
    problems += input_problems(where, winch, cut, N)
    return winch, cut


def _orbit(problems, where, table, typos):
    """The ``[orbit]`` table of a case or of a scenario (``where`` its prefix), as written (rate in
    the case's angle/time, tilt and anomaly in its angle), checked; None if there is none or it
    is invalid (the problems then say why)."""
    if "orbit" not in table:
        return None
    at = f"{where}orbit"
    entry = table["orbit"]
    if not isinstance(entry, dict):
        problems.append(f"{at}: expected a table [{at}] with rate, tilt, anomaly")
        return None
    _unknown(problems, at + ".", entry, ORBIT_KEYS, typos)
    if "rate" not in entry:
        if at + ".rate" not in typos:
            problems.append(f"{at}.rate: missing (the orbit's angular rate, in the case's angle/time)")
        return None
    o = {}
    for k in ("rate", "tilt", "anomaly"):
        v = entry.get(k, 0.0)
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            problems.append(f"{at}.{k}: expected a number, got {v!r}")
        elif not np.isfinite(v):
            problems.append(f"{at}.{k}: must be finite, got {v}")
        elif k == "rate" and v < 0:
            problems.append(f"{at}.rate: must be an angular rate >= 0 (0: no orbit), got {v}")
        else:
            o[k] = float(v)
    return o if len(o) == 3 else None


def _unknown(problems, where, table, allowed, typos=None):
    """Report each key of ``table`` not in ``allowed``; a key close to an allowed one that is
    absent is reported as its typo (one message, and ``typos`` records the intended key)."""
    for key in table:
        if key not in allowed:
            close = difflib.get_close_matches(key, [k for k in allowed if k not in table], n=1, cutoff=0.5)
            hint = f"did you mean {close[0]!r}? " if close else ""
            problems.append(f"{where}{key}: unknown key ({hint}allowed: {', '.join(sorted(allowed))})")
            if close and typos is not None:
                typos.add(where + close[0])


def unit_factors(problems, units):
    """Exact SI factors of the declared ``units`` (the ``[units]`` table), by kind: the keys of
    UNIT_KEYS and the derived ``rate``, ``velocity`` and ``damping``; each bad entry is appended
    to ``problems`` (its factor then 1, so that the other fields are still checked)."""
    if not isinstance(units, dict):
        problems.append("units: expected a table [units]")
        units = {}
    _unknown(problems, "units.", units, set(UNIT_KEYS))
    factor = {"one": 1.0}
    for key, (default, dim) in UNIT_KEYS.items():
        text = units.get(key, default)
        if not isinstance(text, str):
            problems.append(f"units.{key}: expected a unit name, got {text!r}")
            factor[key] = 1.0
            continue
        if text == default:             # SI as spelled here: exactly 1, no need for pint
            factor[key] = 1.0
            continue
        entry = f"{key}:{text}"
        known = _cache()[1].get(entry)
        if isinstance(known, float):    # a factor pint gave before, for this key (dimension checked)
            factor[key] = known
            continue
        ureg = _registry()
        try:
            q = ureg.Quantity(1.0, text)
        except Exception as exc:  # pint raises several unrelated types for bad names
            problems.append(f"units.{key}: unknown unit {text!r} ({type(exc).__name__})")
            factor[key] = 1.0   # placeholder, so that the other fields are still checked
            continue
        if q.dimensionality != ureg.Quantity(1.0, UNIT_KEYS[key][0]).dimensionality:
            problems.append(f"units.{key}: {text!r} is not a unit of {key} (its dimension is "
                            f"{q.dimensionality}, expected {dim or 'dimensionless angle'})")
            factor[key] = 1.0
            continue
        factor[key] = float(q.to_base_units().magnitude) if key != "angle" else float(q.to("rad").magnitude)
        _remember(entry, factor[key])
    factor["rate"] = factor["angle"] / factor["time"]
    factor["velocity"] = factor["length"] / factor["time"]
    factor["damping"] = factor["force"] / factor["velocity"]
    return factor
