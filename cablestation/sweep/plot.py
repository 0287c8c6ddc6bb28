"""Plots of a results file: a metric over one swept parameter, or a map over two."""

import tomllib
from pathlib import Path

import numpy as np

from ..caseio import case_from_dict
from ..errors import InputError
from .metrics import columns
from .store import read_results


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
    from .. import plots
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
