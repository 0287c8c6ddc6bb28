"""Design sweeps and Monte Carlo runs: the sweep file, the points, their metrics, and the driver
that runs them on dask.distributed and keeps every result in a Parquet file.

A sweep file (TOML) names a case and, optionally, a scenario; ``[grid]`` varies parameters as a
full factorial and ``[random]`` draws Monte Carlo samples on top of every grid point. Values
are in the file's ``[units]`` (as in case files, converted exactly to SI by
:mod:`cablestation.caseio`); parameters are addressed by the FMU's variable names.

Each point builds its case (validated as any case is), solves the equilibrium (eq 27),
linearises (eq 87) and, with a scenario, runs the nonlinear and the linear responses. dask
and pyarrow are imported only where the driver and the Parquet files need them: the parsing
and the point functions use the core alone.
"""

import dataclasses
import hashlib
import itertools
import json
import math
import os
import re
import sys
import threading
import time
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from . import checks, defaults, linear, responses
from . import equilibrium as eqm
from .case import Body, Case
from .caseio import _unit_factors, case_from_dict
from .errors import CablestationError, CaseError, InputError

TOP_KEYS = {"case", "scenario", "t_end", "dt", "rtol", "units", "grid", "random"}
EQUILIBRIUM_COLUMNS = ("separation", "tension_min", "tension_max", "freq_min", "freq_max", "growth_max",
                       "spin_limit")
RESPONSE_COLUMNS = ("max_angle", "max_tension", "slack_fraction", "linear_error", "energy_drift")
ENGINES = ("library", "fmu")
META_KEY = b"cablestation.sweep"


# ----------------------------------------------------------------------------- parameters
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
    | cable\[(?P<k>\d+|\*)\]\.(?:(?P<scalar>AE|l0|damping)|(?P<vec>[ab])\[(?P<c>\d+)\])
    | scenario\.(?P<sfield>rates|dq)\[(?P<s>\d+)\])$""", re.X)
_CABLE_UNITS = {"AE": "force", "l0": "length", "damping": "damping", "a": "length", "b": "length"}


def parse_parameter(name, case, has_scenario=True):
    """The :class:`Parameter` that ``name`` addresses in ``case``; raises ValueError with the reason.

    Names are the FMU's (``spin_rate``, ``body1.mass``, ``body2.inertia[1,1]``, ``cable[k].AE``,
    ``cable[k].l0``, ``cable[k].a[i]``, ``cable[k].b[i]``, ``cable[k].damping``; indices from
    1) plus ``cable[*]`` for every cable and ``scenario.rates[i]``, ``scenario.dq[i]``
    (i = 1..9, in the order of q). ``bodyN.inertia[i,j]`` with i != j sets the product of
    inertia in both places, as the tensor is symmetric.
    """
    m = _NAME.match(name)
    if not m:
        raise ValueError("unknown parameter (expected spin_rate, body1.mass, body2.inertia[i,j], cable[k].AE, "
                         "cable[k].l0, cable[k].damping, cable[k].a[i], cable[k].b[i], cable[*]..., "
                         "scenario.rates[i] or scenario.dq[i])")

    def index(text, n, what):
        i = int(text)
        if not 1 <= i <= n:
            raise ValueError(f"{what} index {i} is out of range 1..{n}")
        return i - 1

    if m["spin"]:
        return Parameter(name, "Omega", ((),), "rate")
    if m["body"]:
        if m["mass"]:
            return Parameter(name, f"{m['body']}.mass", ((),), "mass")
        i, j = index(m["i"], 3, "inertia"), index(m["j"], 3, "inertia")
        return Parameter(name, f"{m['body']}.inertia", ((i, j),) if i == j else ((i, j), (j, i)), "inertia")
    if m["k"]:
        cables = range(case.N) if m["k"] == "*" else [index(m["k"], case.N, f"cable (the case has {case.N} cables)")]
        if m["scalar"]:
            return Parameter(name, m["scalar"], tuple((k,) for k in cables), _CABLE_UNITS[m["scalar"]])
        c = index(m["c"], 3, "component")
        return Parameter(name, m["vec"], tuple((k, c) for k in cables), "length")
    if not has_scenario:
        raise ValueError("needs a scenario: add scenario = \"NAME\" to the sweep file")
    i = index(m["s"], 9, "q")
    translational = 3 <= i < 6
    unit = {"rates": ("rate", "velocity"), "dq": ("angle", "length")}[m["sfield"]][translational]
    return Parameter(name, m["sfield"], ((i,),), unit)


# ----------------------------------------------------------------------------- the sweep file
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
        the order of ``names``) set. Raises CaseError, as a case file would, if it is invalid."""
        c = self.case
        sc = c.scenarios[self.scenario] if self.scenario else None
        f = {"Omega": np.array(c.Omega, float), "body1.mass": np.array(c.body1.mass, float),
             "body2.mass": np.array(c.body2.mass, float), "body1.inertia": np.array(c.body1.inertia, float),
             "body2.inertia": np.array(c.body2.inertia, float), "a": np.array(c.a), "b": np.array(c.b),
             "AE": np.array(c.AE), "l0": np.array(c.l0), "damping": np.array(c.damping)}
        if sc is not None:
            f["rates"], f["dq"] = np.array(sc.rates, float), np.array(sc.dq, float)
        for p, v in zip(self.parameters, values, strict=True):
            for entry in p.entries:
                f[p.field][entry] = v
        scenarios = {}
        if sc is not None:
            scenarios[self.scenario] = dataclasses.replace(sc, rates=f["rates"], dq=f["dq"])
        case = Case(name=c.name, body1=Body(float(f["body1.mass"]), f["body1.inertia"]),
                    body2=Body(float(f["body2.mass"]), f["body2.inertia"]), a=f["a"], b=f["b"], AE=f["AE"],
                    l0=f["l0"], damping=f["damping"], Omega=float(f["Omega"]), tension_only=c.tension_only,
                    scenarios=scenarios, description=c.description)
        return case, scenarios.get(self.scenario)

    def fingerprint(self, engine):
        """What must match for a results file to be resumed: the parsed sweep and case files,
        the engine and the package version."""
        from . import __version__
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
    factor = _unit_factors(problems, data.get("units", {}))
    factor["damping"] = factor["force"] / factor["velocity"]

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

    from .cases import bundled_cases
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


# ----------------------------------------------------------------------------- metrics of a point
def equilibrium_metrics(equilibrium, modes):
    """Columns of a point from its equilibrium and the linear model's modes (SI)."""
    t = np.asarray(equilibrium.tensions)
    w = modes.frequencies
    return {"separation": equilibrium.separation, "tension_min": float(t.min()), "tension_max": float(t.max()),
            "freq_min": float(w.min()) if w.size else math.nan, "freq_max": float(w.max()) if w.size else math.nan,
            "growth_max": modes.growth}


def response_metrics(nonlinear, linear_response, equilibrium):
    """Columns of a point from its nonlinear and linear responses.

    ``max_angle`` the largest of the paper's body angles (about body x, y, and z from the line
    of centres, unwrapped) in the nonlinear run [rad]; ``max_tension`` [N]; ``slack_fraction`` the share
    of output times at which some cable pulls with no force; ``linear_error`` the largest
    |linear − nonlinear| distance between the centres [m]; ``energy_drift`` the largest
    |E(t) − E(0)| / |E(0)| of the nonlinear run (zero but for integration error when the cables
    are undamped).
    """
    q = responses.paper_quantities(nonlinear, equilibrium)
    # The z angles are differences of angles each in (-pi, pi]: unwrap the jumps of 2 pi that a
    # large drift of the line of centres about z brings (the output interval is short).
    angle = max(float(np.abs(np.unwrap(q[k]) if k in ("phi3", "theta3") else q[k]).max())
                for k in responses.PAPER_QUANTITIES if k != "distance")
    T = np.asarray(nonlinear.tensions)
    E = np.asarray(nonlinear.energy)
    return {"max_angle": angle, "max_tension": float(T.max()), "slack_fraction": float(np.mean((T <= 0).any(axis=1))),
            "linear_error": responses.compare(nonlinear, linear_response, equilibrium)["distance"][0],
            "energy_drift": float(np.abs(E - E[0]).max() / abs(E[0]))}


def library_point(sweep, values, row):
    """Evaluate one point with the core, adding its columns to ``row`` as they are computed (so
    that a point that fails keeps those it reached)."""
    case, scenario = sweep.design(values)
    row["spin_limit"] = eqm.centrifugal_limit(case)
    e = eqm.solve(case)
    lm = linear.linearize(case, e)
    row.update(equilibrium_metrics(e, lm.modes()))
    if scenario is not None:
        t = responses.time_grid(sweep.t_end or scenario.t_end, sweep.dt)
        q0, qdot0 = responses.initial_q(e, scenario)
        nl = responses.simulate_nonlinear(case, e, q0, qdot0, t, rtol=sweep.rtol)
        li = responses.simulate_linear(lm, q0, qdot0, t)
        row.update(response_metrics(nl, li, e))


# ----------------------------------------------------------------------------- one chunk of points
class PointTimeout(Exception):
    """A point ran past its time limit."""


class _Deadline:
    """Stop the calling thread's work ``seconds`` from now by raising PointTimeout in it.

    The exception is raised asynchronously (CPython's PyThreadState_SetAsyncExc) at the thread's
    next Python instruction; the integrator steps in Python, so it stops within a step. The
    lock makes sure it is never raised once the work is over.
    """

    def __init__(self, seconds):
        self.seconds = seconds
        self.expired = False
        self._running = False
        self._lock = threading.Lock()

    def _fire(self, thread_id):
        import ctypes
        with self._lock:
            if self._running:
                self.expired = True
                ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(thread_id), ctypes.py_object(PointTimeout))

    def __enter__(self):
        if self.seconds:
            self._running = True
            self._timer = threading.Timer(self.seconds, self._fire, args=(threading.get_ident(),))
            self._timer.daemon = True
            self._timer.start()
        return self

    def __exit__(self, *exc):
        if self.seconds:
            with self._lock:
                self._running = False
            self._timer.cancel()
        return False


def run_chunk(sweep, ids, values, engine="library", timeout=None, blob=None):
    """Evaluate the points ``ids`` with ``values`` (one row each, SI); never raises for a point.

    Each row holds ``point``, the parameters, ``error`` (None, or the message that stopped the
    point: a CaseError for an invalid design, a ConvergenceError beyond the centrifugal limit,
    a time-out, or any other exception with its type), the metric columns the point reached and
    ``seconds``, its wall time.
    """
    rows = []
    for pid, v in zip(ids, values, strict=True):
        row = {"point": int(pid), **{n: float(x) for n, x in zip(sweep.names, v, strict=True)}, "error": None}
        metrics = {}
        start = time.perf_counter()
        deadline = _Deadline(timeout)
        try:
            with deadline:
                if engine == "fmu":
                    from .sweep_fmu import fmu_point
                    fmu_point(sweep, v, metrics, blob)
                else:
                    library_point(sweep, v, metrics)
        except PointTimeout:
            row["error"] = f"timed out after {timeout:g} s"
        except CablestationError as exc:
            row["error"] = str(exc)
        except Exception as exc:  # a point's failure of any kind is its result, never the sweep's end
            row["error"] = f"{type(exc).__name__}: {exc}"
        if deadline.expired and not (row["error"] or "").startswith("timed out"):
            row["error"] = f"timed out after {timeout:g} s" + (f" ({row['error']})" if row["error"] else "")
        row.update(metrics)
        row["seconds"] = time.perf_counter() - start
        rows.append(row)
    return rows


# ----------------------------------------------------------------------------- results on disk
def columns(sweep):
    """The results table's columns in order: point, the parameters, error, the metrics, seconds."""
    metrics = EQUILIBRIUM_COLUMNS + (RESPONSE_COLUMNS if sweep.scenario else ())
    return ("point", *sweep.names, "error", *metrics, "seconds")


COLUMN_UNITS = {"point": "", "error": "", "separation": "m", "tension_min": "N", "tension_max": "N",
                "freq_min": "rad/s", "freq_max": "rad/s", "growth_max": "1/s", "spin_limit": "rad/s",
                "max_angle": "rad", "max_tension": "N", "slack_fraction": "1", "linear_error": "m",
                "energy_drift": "1", "seconds": "s"}
SI_UNITS = {"rate": "rad/s", "mass": "kg", "inertia": "kg*m**2", "length": "m", "force": "N", "damping": "N*s/m",
            "velocity": "m/s", "angle": "rad"}


def versions(engine):
    """Versions of what computed the results."""
    import platform
    from importlib import metadata
    names = ["cablestation", "numpy", "scipy", "pint", "dask", "distributed", "pyarrow"]
    names += ["fmpy", "pythonfmu"] if engine == "fmu" else []
    out = {"python": platform.python_version()}
    for n in names:
        try:
            out[n] = metadata.version(n)
        except metadata.PackageNotFoundError:
            out[n] = None
    return out


class ResultStore:
    """The results of one sweep on disk: ``OUT`` when complete and, while running, one Parquet
    file per finished chunk in ``OUT.parts/`` (each written to a temporary name and renamed, so
    a killed run leaves only whole files). :meth:`finish` gathers everything into ``OUT``."""

    def __init__(self, out, sweep, engine):
        self.out = Path(out)
        self.parts = Path(str(out) + ".parts")
        self.sweep = sweep
        self.names = columns(sweep)
        self.fingerprint = sweep.fingerprint(engine)
        units = {p.name: SI_UNITS[p.unit] for p in sweep.parameters}
        self.metadata = {"fingerprint": self.fingerprint, "engine": engine, "sweep_file": sweep.text,
                         "sweep_path": sweep.source, "case_file": sweep.case_text, "scenario": sweep.scenario,
                         "grid": list(sweep.grid), "random": list(sweep.random),
                         "points": sweep.size, "units": {n: units.get(n, COLUMN_UNITS.get(n)) for n in self.names},
                         "versions": versions(engine)}

    def _schema(self):
        import pyarrow as pa
        fields = [pa.field(n, pa.int64() if n == "point" else pa.string() if n == "error" else pa.float64())
                  for n in self.names]
        return pa.schema(fields, metadata={META_KEY: json.dumps(self.metadata)})

    def _table(self, rows):
        import pyarrow as pa
        return pa.Table.from_pylist([{n: r.get(n) for n in self.names} for r in rows], schema=self._schema())

    def _check(self, path):
        """Raise InputError unless the Parquet file at ``path`` holds results of this very sweep."""
        import pyarrow.parquet as pq
        try:
            meta = pq.read_schema(path).metadata or {}
            theirs = json.loads(meta[META_KEY]).get("fingerprint") if META_KEY in meta else None
        except Exception as exc:
            raise InputError(f"--out: cannot read {path} as the results of a sweep ({exc})") from None
        if theirs != self.fingerprint:
            raise InputError(f"--out: {path} holds the results of a different sweep (its sweep file, case, engine "
                             f"or cablestation version differ); give another --out or remove it")

    def _existing(self):
        files = [self.out] if self.out.exists() else []
        if self.parts.is_dir():
            for tmp in self.parts.glob("*.tmp"):
                tmp.unlink()                            # a chunk that a killed run was writing
            files += sorted(self.parts.glob("*.parquet"))
        for f in files:
            self._check(f)
        return files

    def done(self):
        """The ids of the points already computed (in OUT or in OUT.parts/)."""
        import pyarrow.parquet as pq
        ids = set()
        for f in self._existing():
            ids.update(pq.read_table(f, columns=["point"]).column("point").to_pylist())
        return ids

    def write_part(self, rows):
        import pyarrow.parquet as pq
        self.parts.mkdir(parents=True, exist_ok=True)
        name = f"chunk-{min(r['point'] for r in rows):09d}-{os.getpid()}-{time.time_ns()}"
        tmp = self.parts / f"{name}.tmp"
        pq.write_table(self._table(rows), tmp)
        os.replace(tmp, self.parts / f"{name}.parquet")

    def finish(self):
        """Gather OUT and the parts into OUT, one row per point in order of ``point``; returns the
        table. A point found twice (a run killed between writing OUT and removing the parts) is
        kept once."""
        import shutil

        import pyarrow as pa
        import pyarrow.compute as pc
        import pyarrow.parquet as pq
        files = self._existing()
        tables = [pq.read_table(f).cast(self._schema()) for f in files]
        table = pa.concat_tables(tables) if tables else self._table([])
        table = table.take(pc.sort_indices(table, [("point", "ascending")]))
        ids = table.column("point").to_numpy()
        keep = np.r_[True, ids[1:] != ids[:-1]] if len(ids) else np.zeros(0, bool)
        table = table.filter(pa.array(keep)).replace_schema_metadata({META_KEY: json.dumps(self.metadata)})
        tmp = self.out.with_name(self.out.name + ".tmp")
        pq.write_table(table, tmp)
        os.replace(tmp, self.out)
        shutil.rmtree(self.parts, ignore_errors=True)
        return table


def read_results(path):
    """A results file as (columns: dict name -> numpy array, metadata: dict). ``error`` is an
    object array with None for the points that succeeded; missing metrics are NaN."""
    import pyarrow.parquet as pq
    table = pq.read_table(path)
    meta = json.loads((table.schema.metadata or {}).get(META_KEY, b"{}"))
    cols = {}
    for name in table.column_names:
        col = table.column(name)
        if name == "error":
            cols[name] = np.array(col.to_pylist(), dtype=object)
        else:
            cols[name] = col.to_numpy(zero_copy_only=False).astype(float if name != "point" else np.int64)
    return cols, meta


# ----------------------------------------------------------------------------- progress
class Progress:
    """Points done, failed, rate and ETA on a stream (stderr): one line redrawn on a terminal,
    a new line every 10 % (or 30 s) otherwise."""

    def __init__(self, total, stream=None, enabled=True):
        self.total, self.done, self.failed = total, 0, 0
        self.stream = stream or sys.stderr
        self.enabled = enabled and total > 0
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.start = self._last = time.perf_counter()
        self._last_done = 0

    def update(self, n, failed):
        self.done += n
        self.failed += failed
        if not self.enabled:
            return
        now = time.perf_counter()
        if self.tty or self.done == self.total or self.done - self._last_done >= self.total / 10 \
                or now - self._last >= 30:
            self._last, self._last_done = now, self.done
            self.stream.write(("\r" if self.tty else "") + self.line(now) + ("" if self.tty else "\n"))
            self.stream.flush()

    def line(self, now=None):
        elapsed = (now or time.perf_counter()) - self.start
        rate = self.done / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else math.inf
        width = 24
        bar = "#" * int(width * self.done / self.total) if self.total else ""
        return (f"[{bar:<{width}}] {self.done}/{self.total} points, {self.failed} failed, {rate:.3g} points/s, "
                f"ETA {_duration(eta)}")

    def close(self):
        if self.enabled and self.tty:
            self.stream.write("\n")
            self.stream.flush()


def _duration(s):
    if not math.isfinite(s):
        return "?"
    s = int(round(s))
    return f"{s // 3600}h{s % 3600 // 60:02d}m" if s >= 3600 else f"{s // 60}m{s % 60:02d}s" if s >= 60 else f"{s}s"


# ----------------------------------------------------------------------------- the driver
@dataclass(frozen=True)
class SweepRun:
    """What a run did: ``total`` points in the sweep, ``resumed`` found already computed,
    ``computed`` in this run, ``failed`` (with an error) among all rows of ``out``."""

    out: Path
    total: int
    resumed: int
    computed: int
    failed: int
    seconds: float


def _worker_version():
    from . import __version__
    return __version__


def _start_client(workers, scheduler):
    """A dask.distributed Client: to ``scheduler`` if given, else to a new local cluster of
    ``workers`` processes (default: one per core), one thread each. Returns (client, cluster)."""
    from dask.distributed import Client, LocalCluster
    if scheduler:
        try:
            client = Client(scheduler, timeout="20s")
        except OSError as exc:
            raise InputError(f"--scheduler: cannot connect to {scheduler}: {exc}") from None
        try:
            client.wait_for_workers(1, timeout=60)
        except TimeoutError:
            client.close()
            raise InputError(f"--scheduler: no worker joined {scheduler} within 60 s "
                             "(start some with: dask worker ADDRESS)") from None
        return client, None
    n = workers or os.cpu_count() or 1
    cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0")
    return Client(cluster), cluster


def run(sweep, out, engine="library", workers=None, scheduler=None, chunk=None, timeout=None, quiet=False,
        stream=None):
    """Run the points of ``sweep`` not yet in ``out`` and gather all of them into ``out``.

    Chunks of points run as tasks on dask.distributed; each finished chunk is written at once
    (see :class:`ResultStore`), so a run that is killed loses only the chunks in flight, and
    the same command started again computes only the missing points. A point that fails is a
    row with its error; a worker that dies is replaced by its nanny and dask reruns its tasks
    elsewhere (a single point that keeps killing workers is recorded as an error).
    """
    stream = stream or sys.stderr
    if engine not in ENGINES:
        raise InputError(f"--engine: expected one of {', '.join(ENGINES)}, got {engine!r}")
    if chunk is not None and (isinstance(chunk, bool) or not isinstance(chunk, int) or chunk < 1):
        raise InputError(f"--chunk: must be a whole number >= 1, got {chunk!r}")
    if timeout is not None and not (math.isfinite(timeout) and timeout > 0):
        raise InputError(f"--timeout: must be a finite number of seconds > 0, got {timeout!r}")
    if workers is not None and scheduler:
        raise InputError("--workers, --scheduler: give one or the other (the cluster at --scheduler has its own)")
    if workers is not None and workers < 1:
        raise InputError(f"--workers: must be >= 1, got {workers}")
    start = time.perf_counter()
    store = ResultStore(out, sweep, engine)
    ids, values = sweep.points()
    done = store.done()
    todo = np.flatnonzero(~np.isin(ids, np.fromiter(done, np.int64, len(done))))
    say = (lambda msg: None) if quiet else (lambda msg: print(msg, file=stream, flush=True))
    if done:
        say(f"resuming {out}: {len(done)} of {len(ids)} points already computed, {len(todo)} to go")
    computed = 0
    if len(todo):
        computed = _compute(sweep, store, ids[todo], values[todo], engine, workers, scheduler, chunk, timeout,
                            quiet, stream, say)
    table = store.finish()
    succeeded = table.column("error").null_count
    return SweepRun(out=Path(out), total=len(ids), resumed=len(done), computed=computed,
                    failed=table.num_rows - succeeded, seconds=time.perf_counter() - start)


def _compute(sweep, store, ids, values, engine, workers, scheduler, chunk, timeout, quiet, stream, say):
    from dask.distributed import as_completed
    from distributed.scheduler import KilledWorker

    blob = None
    if engine == "fmu":
        from .sweep_fmu import build_fmu
        blob = build_fmu(sweep, say)
    client, cluster = _start_client(workers, scheduler)
    progress = Progress(len(ids), stream, enabled=not quiet)
    computed = 0
    try:
        theirs = client.run(_worker_version)
        from . import __version__
        odd = {w: v for w, v in theirs.items() if v != __version__}
        if odd:
            raise CablestationError(f"the workers must run cablestation {__version__}; found "
                                    + ", ".join(f"{v} on {w}" for w, v in odd.items()))
        threads = sum(w["nthreads"] for w in client.scheduler_info()["workers"].values())
        size = chunk or max(1, min(50, math.ceil(len(ids) / (8 * threads))))
        sweep_f = client.scatter(sweep, broadcast=True)
        blob_f = client.scatter(blob, broadcast=True) if blob is not None else None
        say(f"{len(ids)} points on {threads} worker{'s' if threads != 1 else ''} "
            f"({client.scheduler.address}), {size} per task, engine {engine}")

        def submit(i, j):
            return client.submit(run_chunk, sweep_f, ids[i:j], values[i:j], engine, timeout, blob_f, pure=False)

        tasks = {}
        for i in range(0, len(ids), size):
            tasks[submit(i, min(i + size, len(ids)))] = (i, min(i + size, len(ids)))
        pending = as_completed(list(tasks))
        for fut in pending:
            i, j = tasks.pop(fut)
            try:
                rows = fut.result()
            except KilledWorker as exc:
                if j - i > 1:                     # find the point that kills workers: one task each
                    for k in range(i, j):
                        new = submit(k, k + 1)
                        tasks[new] = (k, k + 1)
                        pending.add(new)
                    continue
                rows = [{"point": int(ids[i]), **dict(zip(sweep.names, map(float, values[i]), strict=True)),
                         "error": f"the worker computing this point died repeatedly ({exc})"}]
            store.write_part(rows)
            computed += len(rows)
            progress.update(len(rows), sum(r["error"] is not None for r in rows))
    except KeyboardInterrupt:
        progress.close()
        say(f"interrupted: {computed} points saved in {store.parts}; run the same command to resume")
        raise
    else:
        progress.close()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return computed


# ----------------------------------------------------------------------------- plots
def check_plot(sweep, x, y, metric):
    """Raise InputError unless X and Y (or "-") are swept parameters and METRIC a column."""
    problems = []
    for label, name in (("X", x), ("Y", y)):
        if not (name in sweep.names or (label == "Y" and name == "-")):
            problems.append(f"--plot {label}: {name!r} is not a swept parameter (swept: {', '.join(sweep.names)}"
                            + ("; - for none" if label == "Y" else "") + ")")
    if x == y:
        problems.append(f"--plot: X and Y are both {x!r}")
    metrics = [c for c in columns(sweep) if c not in ("point", "error", *sweep.names)]
    if metric not in metrics:
        problems.append(f"--plot METRIC: {metric!r} is not a result column (columns: {', '.join(metrics)})")
    if problems:
        raise InputError("; ".join(problems))


def plot(results, x, y, metric, path):
    """Draw METRIC of a results file over X (and Y, unless "-" or not varied) to ``path`` (PNG)."""
    from . import plots
    cols, meta = read_results(results)
    names = [n for n in cols if n not in ("point", "error")]
    problems = [f"--plot: {n!r} is not a column of {results}" for n in (x, metric) + ((y,) if y != "-" else ())
                if n not in names]
    if problems:
        raise InputError("; ".join(problems))
    failed = np.array([e is not None for e in cols["error"]], bool)
    if "spin_rate" in cols:
        Omega = cols["spin_rate"]
    else:
        Omega = np.full(len(failed), case_from_dict(tomllib.loads(meta["case_file"])).Omega)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.abs(Omega) / cols["spin_limit"]
    units = meta.get("units", {})
    labels = {n: f"{n} [{units[n]}]" if units.get(n) not in (None, "", "1") else n for n in cols}
    yy = None if y == "-" or len(np.unique(cols[y])) < 2 else (y, cols[y])
    title = (f"{Path(meta.get('sweep_path', results)).name}: {metric}, {len(failed)} points "
             f"({int(failed.sum())} invalid or failed), engine {meta.get('engine')}")
    grid = yy is not None and {x, y} <= set(meta.get("grid", ()))
    return plots.sweep_map(path, (x, cols[x]), yy, (metric, cols[metric]), failed, ratio, title=title, labels=labels,
                           grid=grid)
