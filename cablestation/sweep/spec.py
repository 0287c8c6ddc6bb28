"""The sweep file: its parameter grammar, its checks and the points it defines.

A sweep file (TOML) names a case and, optionally, a scenario; ``[grid]`` varies parameters as a
full factorial and ``[random]`` draws Monte Carlo samples on top of every grid point. Values
are in the file's ``[units]`` (as in case files, converted exactly to SI by
:func:`cablestation.caseio.unit_factors`); parameters are addressed by the FMU's variable names.
"""

import dataclasses
import hashlib
import itertools
import json
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .. import checks, defaults, responses
from ..case import Body, Case, Orbit
from ..caseio import case_from_dict, unit_factors
from ..errors import CablestationError, CaseError, InputError

TOP_KEYS = {"case", "scenario", "t_end", "dt", "rtol", "units", "grid", "random"}
SI_UNITS = {"rate": "rad/s", "mass": "kg", "inertia": "kg*m**2", "length": "m", "force": "N", "damping": "N*s/m",
            "velocity": "m/s", "angle": "rad"}
"""The SI unit of each kind of parameter value (the kinds of :func:`cablestation.caseio.unit_factors`)."""



@dataclass(frozen=True)
class Parameter:
    """One swept quantity: its name as written, the case field it sets, the entries of that
    field (0-based index tuples, several for ``cable[*]`` and for a product of inertia) and the
    kind of unit its values are given in (a key of caseio's unit factors)."""

    name: str
    field: str
    entries: tuple
    unit: str


_NAME = re.compile(r"""^(?:(?P<spin>spin_rate)
    | (?P<body>body[12])\.(?:(?P<mass>mass)|inertia\[(?P<i>\d+),(?P<j>\d+)\])
    | cable\[(?P<k>\d+|\*)\]\.(?:(?P<scalar>AE|l0|damping|mass)|(?P<vec>[ab])\[(?P<c>\d+)\])
    | orbit\.(?P<orbit>rate|tilt|anomaly)
    | scenario\.(?P<sfield>rates|dq)\[(?P<s>\d+)\])$""", re.X)
_ORBIT = ("rate", "tilt", "anomaly")
_CABLE_UNITS = {"AE": "force", "l0": "length", "damping": "damping", "mass": "mass", "a": "length", "b": "length"}
_CABLE_FIELDS = {"AE": "AE", "l0": "l0", "damping": "damping", "mass": "cable_mass"}
_STRUCTURAL = re.compile(r"^cable\[(\d+|\*)\]\.segments$")


def parse_parameter(name, case, has_scenario=True):
    """The :class:`Parameter` that ``name`` addresses in ``case``; raises ValueError with the reason.

    Names are the FMU's (``spin_rate``, ``body1.mass``, ``body2.inertia[1,1]``, ``cable[k].AE``,
    ``cable[k].l0``, ``cable[k].a[i]``, ``cable[k].b[i]``, ``cable[k].damping``; indices from
    1) plus ``cable[*]`` for every cable, ``cable[k].mass`` (a cable's mass, docs/cables.md; its
    ``segments`` are the model's size, not a parameter) and ``scenario.rates[i]``,
    ``scenario.dq[i]`` (i = 1..9, in the order of q). ``bodyN.inertia[i,j]`` with i != j sets
    the product of inertia in both places, as the tensor is symmetric. With cables that have
    mass, the bodies' and attachments' parameters are those declared, before the cables' end
    halves are lumped in (:meth:`Sweep.design` lumps each point's once).
    """
    if _STRUCTURAL.match(name):
        raise ValueError("a cable's segments set the model's size (its nodes and coordinates), so they are not "
                         "swept; set them in the case file (docs/cables.md)")
    m = _NAME.match(name)
    if not m:
        raise ValueError("unknown parameter (expected spin_rate, body1.mass, body2.inertia[i,j], cable[k].AE, "
                         "cable[k].l0, cable[k].damping, cable[k].mass, cable[k].a[i], cable[k].b[i], cable[*]..., "
                         "orbit.rate, orbit.tilt, orbit.anomaly, scenario.rates[i] or scenario.dq[i])")

    def index(text, n, what):
        i = int(text)
        if not 1 <= i <= n:
            raise ValueError(f"{what} index {i} is out of range 1..{n}")
        return i - 1

    if m["spin"]:
        return Parameter(name, "Omega", ((),), "rate")
    if m["orbit"]:
        return Parameter(name, "orbit", ((_ORBIT.index(m["orbit"]),),), "rate" if m["orbit"] == "rate" else "angle")
    if m["body"]:
        if m["mass"]:
            return Parameter(name, f"{m['body']}.mass", ((),), "mass")
        i, j = index(m["i"], 3, "inertia"), index(m["j"], 3, "inertia")
        return Parameter(name, f"{m['body']}.inertia", ((i, j),) if i == j else ((i, j), (j, i)), "inertia")
    if m["k"]:
        cables = range(case.N) if m["k"] == "*" else [index(m["k"], case.N, f"cable (the case has {case.N} cables)")]
        if m["scalar"]:
            return Parameter(name, _CABLE_FIELDS[m["scalar"]], tuple((k,) for k in cables), _CABLE_UNITS[m["scalar"]])
        c = index(m["c"], 3, "component")
        return Parameter(name, m["vec"], tuple((k, c) for k in cables), "length")
    if not has_scenario:
        raise ValueError("needs a scenario: add scenario = \"NAME\" to the sweep file")
    i = index(m["s"], 9, "q")
    translational = 3 <= i < 6
    unit = {"rates": ("rate", "velocity"), "dq": ("angle", "length")}[m["sfield"]][translational]
    return Parameter(name, m["sfield"], ((i,),), unit)



@dataclass(frozen=True)
class Sweep:
    """A parsed sweep: the base case (SI), the scenario and the parameters, with values in SI.

    ``grid`` maps each grid parameter to its values, shape (n_k,); ``random`` maps each
    Monte Carlo parameter to its distribution, ``("normal", mean, std)`` or
    ``("uniform", low, high)``, drawn ``n`` times with numpy's default generator seeded with
    ``seed``. The points are the full factorial of the grid, each combined with every draw.
    """

    source: str
    text: str
    case: Case
    case_text: str
    scenario: str | None
    t_end: float | None
    dt: float
    rtol: float
    parameters: tuple
    grid: dict
    random: dict
    n: int
    seed: int | None

    @property
    def names(self):
        """Parameter names in column order: grid first, then random, each as in the file."""
        return tuple(p.name for p in self.parameters)

    @property
    def inputs(self):
        """Whether the scenario has winches or cuts: inputs of the nonlinear model only, so its
        points have no linear response."""
        sc = self.case.scenarios.get(self.scenario) if self.scenario else None
        return bool(sc is not None and (sc.winch or sc.cut))

    @property
    def runs_linear(self):
        """Whether the points have a linear response: not where winches or cuts act, nor on an
        orbit (the case's, the scenario's or a swept one: the linear model is the orbit-free
        system's)."""
        sc = self.case.scenarios.get(self.scenario) if self.scenario else None
        orbit = self.case.orbit_for(sc)
        on_orbit = (orbit is not None and orbit.rate > 0) or any(p.field == "orbit" for p in self.parameters)
        return not self.inputs and not on_orbit

    @property
    def size(self):
        """Number of points: the grid's size times the number of draws."""
        return math.prod(len(v) for v in self.grid.values()) * self.n

    def points(self):
        """(ids, values): ids (n,) int64 and values (n, len(names)) float, SI.

        Point ``g * n + s`` is grid combination g (C order over the grid parameters as written)
        with draw s. Every draw is taken once and shared by all grid points (common random
        numbers), so the ids and values depend only on the sweep file.
        """
        grid = [self.grid[p.name] for p in self.parameters if p.name in self.grid]
        combos = np.array(list(itertools.product(*grid)), float).reshape(math.prod(map(len, grid)), len(grid))
        rng = np.random.default_rng(self.seed)
        draws = []
        for p in self.parameters:
            if p.name in self.random:
                kind, a, b = self.random[p.name]
                draws.append(rng.normal(a, b, self.n) if kind == "normal" else rng.uniform(a, b, self.n))
        draws = np.array(draws, float).T.reshape(self.n, len(draws))
        values = np.hstack([np.repeat(combos, self.n, axis=0), np.tile(draws, (len(combos), 1))])
        return np.arange(len(values), dtype=np.int64), values

    def design(self, values):
        """The case (and scenario, or None) of one point: the base case with ``values`` (SI, in
        the order of ``names``) set. Raises CaseError, as a case file would, if it is invalid.

        With cables that have mass the point is built from the declared bodies and attachments
        (``Case.declared``), and its Case lumps the point's cable masses into them once."""
        c = self.case
        d = c.declared if c.declared is not None else c       # the bodies and attachments as declared
        sc = c.scenarios[self.scenario] if self.scenario else None
        f = {"Omega": np.array(c.Omega, float), "body1.mass": np.array(d.body1.mass, float),
             "body2.mass": np.array(d.body2.mass, float), "body1.inertia": np.array(d.body1.inertia, float),
             "body2.inertia": np.array(d.body2.inertia, float), "a": np.array(d.a), "b": np.array(d.b),
             "AE": np.array(c.AE), "l0": np.array(c.l0), "damping": np.array(c.damping),
             "cable_mass": np.array(c.cable_mass)}
        if sc is not None:
            f["rates"], f["dq"] = np.array(sc.rates, float), np.array(sc.dq, float)
        orbit = c.orbit_for(sc)
        f["orbit"] = np.array([orbit.rate, orbit.tilt, orbit.anomaly] if orbit else [0.0, 0.0, 0.0])
        for p, v in zip(self.parameters, values, strict=True):
            for entry in p.entries:
                f[p.field][entry] = v
        swept = any(p.field == "orbit" for p in self.parameters)
        orbit = Orbit(*map(float, f["orbit"])) if swept or orbit is not None else None
        scenarios = {}
        if sc is not None:      # a scenario's own orbit wins over the case's (Case.orbit_for): it takes the values
            scenarios[self.scenario] = dataclasses.replace(sc, rates=f["rates"], dq=f["dq"],
                                                           orbit=orbit if sc.orbit is not None else None)
        case = Case(name=c.name, body1=Body(float(f["body1.mass"]), f["body1.inertia"]),
                    body2=Body(float(f["body2.mass"]), f["body2.inertia"]), a=f["a"], b=f["b"], AE=f["AE"],
                    l0=f["l0"], damping=f["damping"], cable_mass=f["cable_mass"], segments=c.segments,
                    Omega=float(f["Omega"]), tension_only=c.tension_only,
                    scenarios=scenarios, description=c.description,
                    orbit=orbit if (sc is None or sc.orbit is None) else c.orbit)
        return case, scenarios.get(self.scenario)

    def fingerprint(self, engine):
        """What must match for a results file to be resumed: the parsed sweep and case files,
        the engine and the package version."""
        from .. import __version__
        blob = json.dumps({"sweep": tomllib.loads(self.text), "case": tomllib.loads(self.case_text),
                           "engine": engine, "version": __version__}, sort_keys=True, default=str)
        return hashlib.sha256(blob.encode()).hexdigest()


def load_sweep(path):
    """Read and check a sweep file; raises CaseError naming the file, each bad key and the reason
    (all problems at once) before anything runs."""
    source = str(path)
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise CaseError([f"cannot read sweep file: {exc.strerror}"], source) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise CaseError([f"not valid TOML: {exc}"], source) from None
    return sweep_from_dict(data, source, text, base=Path(path).parent)


def sweep_from_dict(data, source="sweep", text="", base=Path(".")):
    """Build a :class:`Sweep` from the parsed TOML; see :func:`load_sweep`."""
    problems = []
    for key in data:
        if key not in TOP_KEYS:
            problems.append(f"{key}: unknown key (allowed: {', '.join(sorted(TOP_KEYS))})")
    factor = unit_factors(problems, data.get("units", {}))

    case_ref = data.get("case")
    case = case_text = None
    if not isinstance(case_ref, str):
        problems.append(f"case: expected a bundled case name or a path, got {case_ref!r}" if case_ref is not None
                        else "case: missing (a bundled case name such as \"fig3\" or a path to a case file)")
    else:
        case, case_text = _load_case_text(case_ref, base, problems)

    scenario = data.get("scenario")
    if scenario is not None:
        if not isinstance(scenario, str):
            problems.append(f"scenario: expected a scenario name, got {scenario!r}")
            scenario = None
        elif case is not None and scenario not in case.scenarios:
            known = ", ".join(sorted(case.scenarios)) or "none"
            problems.append(f"scenario: unknown scenario {scenario!r} in case {case.name} (known: {known})")
            scenario = None

    def positive(key, unit, default):
        v = data.get(key, default)
        if v is None:
            return None
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (math.isfinite(v) and v > 0):
            problems.append(f"{key}: must be a finite number > 0, got {v!r}")
            return default
        return float(v) * factor[unit]

    t_end = positive("t_end", "time", None)
    dt = positive("dt", "time", defaults.DT / factor["time"])
    rtol = data.get("rtol", defaults.RTOL)
    try:
        rtol = checks.rtol(rtol)
    except InputError as exc:
        problems.append(str(exc))
        rtol = defaults.RTOL
    for key in ("t_end", "dt", "rtol"):
        if key in data and "scenario" not in data:
            problems.append(f"{key}: only used with a scenario (add scenario = \"NAME\")")
    if scenario is not None and case is not None:
        try:
            responses.time_grid(t_end or case.scenarios[scenario].t_end, dt)
        except CablestationError as exc:
            problems.append(str(exc))

    winched = set()          # 0-based cables whose l0 a winch of the scenario schedules
    if scenario is not None and case is not None:
        for w in case.scenarios[scenario].winch:
            winched |= set(range(case.N)) if w.cable == "all" else {w.cable - 1}
    grid, random, params = {}, {}, []
    grid_table, random_table = data.get("grid", {}), data.get("random", {})
    for key, table in (("grid", grid_table), ("random", random_table)):
        if not isinstance(table, dict):
            problems.append(f"{key}: expected a table [{key}]")
    grid_table = grid_table if isinstance(grid_table, dict) else {}
    random_table = random_table if isinstance(random_table, dict) else {}

    def parameter(where, name):
        if case is None:
            return None
        try:
            p = parse_parameter(name, case, has_scenario="scenario" in data)
        except ValueError as exc:
            problems.append(f"{where}.{_quote(name)}: {exc}")
            return None
        if name in grid or name in random:
            problems.append(f"{where}.{_quote(name)}: swept twice (in [grid] and [random])")
            return None
        overlap = [q.name for q in params if q.field == p.field and set(q.entries) & set(p.entries)]
        if overlap:
            problems.append(f"{where}.{_quote(name)}: sets the same entry as {overlap[0]!r}")
            return None
        wound = sorted(k + 1 for (k,) in p.entries if k in winched) if p.field == "l0" else []
        if wound:
            problems.append(f"{where}.{_quote(name)}: the winch of scenario {scenario!r} sets the unstretched "
                            f"length of cable {wound[0]} during the run, so the swept value would reach only "
                            "the equilibrium (sweep the winch's schedule in a case file instead)")
            return None
        return p

    for name, spec in grid_table.items():
        where = f"grid.{_quote(name)}"
        p = parameter("grid", name)
        values = _grid_values(where, spec, problems)
        if p is not None and values is not None:
            params.append(p)
            grid[name] = values * factor[p.unit]
    n, seed = 1, None
    if random_table:
        n = random_table.get("n")
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            problems.append(f"random.n: must be a whole number >= 1 (the number of draws), got {n!r}")
            n = 1
        seed = random_table.get("seed")
        if seed is not None and (isinstance(seed, bool) or not isinstance(seed, int) or seed < 0):
            problems.append(f"random.seed: must be a whole number >= 0, got {seed!r}")
            seed = None
        if seed is None:
            problems.append("random.seed: missing (a Monte Carlo sweep needs a seed, so that a resumed or "
                            "repeated run draws the same points)")
        for name, spec in random_table.items():
            if name in ("n", "seed"):
                continue
            where = f"random.{_quote(name)}"
            p = parameter("random", name)
            dist = _distribution(where, spec, problems)
            if p is not None and dist is not None:
                params.append(p)
                random[name] = (dist[0], dist[1] * factor[p.unit], dist[2] * factor[p.unit])
        if not random:
            problems.append("random: no parameter to draw (add e.g. \"body2.mass\" = { uniform = [LOW, HIGH] })")
    if not params and not problems:
        problems.append("grid, random: nothing to sweep (give at least one parameter in [grid] or [random])")
    if problems:
        raise CaseError(problems, source)
    params.sort(key=lambda p: p.name not in grid)       # grid columns first, each group as written
    return Sweep(source=source, text=text, case=case, case_text=case_text, scenario=scenario, t_end=t_end, dt=dt,
                 rtol=rtol, parameters=tuple(params), grid=grid, random=random, n=n if random else 1,
                 seed=seed)


def _quote(name):
    return f'"{name}"' if re.search(r"[^A-Za-z0-9_]", name) else name


def _load_case_text(ref, base, problems):
    """The base case and its TOML text, from a bundled name or a path (relative to the sweep file)."""
    from importlib import resources

    from ..cases import bundled_cases
    if not Path(ref).suffix and ref in bundled_cases():
        text, source = resources.files("cablestation.cases").joinpath(f"{ref}.toml").read_text(), ref
    else:
        path = Path(ref) if Path(ref).is_absolute() else base / ref
        try:
            text, source = path.read_text(), str(path)
        except OSError as exc:
            problems.append(f"case: cannot read {str(path)!r}: {exc.strerror} "
                            f"(bundled cases: {', '.join(bundled_cases())})")
            return None, None
    try:
        return case_from_dict(tomllib.loads(text), source), text
    except tomllib.TOMLDecodeError as exc:
        problems.append(f"case: {source} is not valid TOML: {exc}")
    except CaseError as exc:
        problems.append(f"case: {exc}")
    return None, None


def _number(v):
    return not isinstance(v, bool) and isinstance(v, (int, float)) and math.isfinite(v)


def _grid_values(where, spec, problems):
    """Values of one grid parameter: { start, stop, num } (inclusive, evenly spaced) or { values = [...] }."""
    if isinstance(spec, dict) and set(spec) == {"values"}:
        v = spec["values"]
        if isinstance(v, list) and v and all(_number(x) for x in v):
            return np.array(v, float)
        problems.append(f"{where}.values: expected a non-empty list of finite numbers, got {v!r}")
        return None
    if isinstance(spec, dict) and set(spec) == {"start", "stop", "num"}:
        a, b, num = spec["start"], spec["stop"], spec["num"]
        bad = [k for k, x in (("start", a), ("stop", b)) if not _number(x)]
        for k in bad:
            problems.append(f"{where}.{k}: expected a finite number, got {spec[k]!r}")
        if isinstance(num, bool) or not isinstance(num, int) or num < 1:
            problems.append(f"{where}.num: must be a whole number >= 1, got {num!r}")
            return None
        return None if bad else np.linspace(a, b, num)
    problems.append(f"{where}: expected {{ start = A, stop = B, num = N }} or {{ values = [...] }}, got {spec!r}")
    return None


def _distribution(where, spec, problems):
    """A Monte Carlo distribution: { normal = [mean, std] } or { uniform = [low, high] }."""
    if isinstance(spec, dict) and len(spec) == 1 and next(iter(spec)) in ("normal", "uniform"):
        kind, v = next(iter(spec.items()))
        if isinstance(v, list) and len(v) == 2 and all(_number(x) for x in v):
            a, b = float(v[0]), float(v[1])
            if kind == "normal" and b < 0:
                problems.append(f"{where}.normal: the standard deviation must be >= 0, got {b!r}")
                return None
            if kind == "uniform" and b < a:
                problems.append(f"{where}.uniform: expected [low, high] with low <= high, got {v!r}")
                return None
            return kind, a, b
        problems.append(f"{where}.{kind}: expected two finite numbers, got {v!r}")
        return None
    problems.append(f"{where}: expected {{ normal = [MEAN, STD] }} or {{ uniform = [LOW, HIGH] }}, got {spec!r}")
    return None


