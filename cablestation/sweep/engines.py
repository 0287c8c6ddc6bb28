"""How a point is evaluated: the engines, one table ``{name: Engine}``, and the runner of a chunk
of points with its watchdog.

An engine's point function adds the point's columns to a row as they are computed (so that a
point that fails keeps those it reached); its preparation, if any, runs once on the client and
its result is shipped to the workers (the FMU engine's FMU, as bytes).
"""

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

from .. import equilibrium as eqm
from ..api import Station
from ..errors import CablestationError
from .fmu_engine import build_fmu, fmu_point
from .metrics import equilibrium_metrics, response_metrics


def library_point(sweep, values, row, prepared=None):
    """Evaluate one point with the library, as :class:`~cablestation.api.Station` does for a case:
    the equilibrium, the modes and, with a scenario, its nonlinear run (winches and cuts
    included) and, unless winches or cuts act or the point is on an orbit, the linear run."""
    case, scenario = sweep.design(values)
    row["spin_limit"] = eqm.centrifugal_limit(case)
    st = Station(case)
    row.update(equilibrium_metrics(st.equilibrium, st.modes()))
    if scenario is not None:
        nl = st.simulate(sweep.scenario, t_end=sweep.t_end, dt=sweep.dt, rtol=sweep.rtol)
        li = st.simulate(sweep.scenario, "linear", t=nl.t) if sweep.runs_linear else None
        row.update(response_metrics(nl, li, st.equilibrium))


@dataclass(frozen=True)
class Engine:
    """``point(sweep, values, row, prepared)`` evaluates one point into ``row``;
    ``prepare(sweep, say)`` (or None) makes once, on the client, what every point needs
    (``prepared``); ``packages`` are the optional packages whose versions the results record."""

    point: Callable
    prepare: Callable | None = None
    packages: tuple = ()


ENGINES = {"library": Engine(library_point),
           "fmu": Engine(fmu_point, prepare=build_fmu, packages=("fmpy", "pythonfmu"))}


# ----------------------------------------------------------------------------- one chunk of points
class PointTimeout(Exception):
    """A point ran past its time limit."""


class _Deadline:
    """Stop the calling thread's work ``seconds`` from now by raising PointTimeout in it.

    The exception is raised asynchronously (CPython's PyThreadState_SetAsyncExc) at the thread's
    next Python instruction, so a stretch of compiled work runs to its end first. The lock
    makes sure it is never raised once the work is over.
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


def run_chunk(sweep, ids, values, engine="library", timeout=None, prepared=None):
    """Evaluate the points ``ids`` with ``values`` (one row each, SI); never raises for a point.

    Each row holds ``point``, the parameters, ``error`` (None, or the message that stopped the
    point: a CaseError for an invalid design, a ConvergenceError beyond the centrifugal limit,
    a time-out, or any other exception with its type), the metric columns the point reached and
    ``seconds``, its wall time.
    """
    point = ENGINES[engine].point
    rows = []
    for pid, v in zip(ids, values, strict=True):
        row = {"point": int(pid), **{n: float(x) for n, x in zip(sweep.names, v, strict=True)}, "error": None}
        metrics = {}
        start = time.perf_counter()
        deadline = _Deadline(timeout)
        try:
            with deadline:
                point(sweep, v, metrics, prepared)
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


