"""The checks at the door: inputs that are not case data, validated once where they enter.

Each function returns the input converted (float, ndarray) or raises :class:`InputError`
naming the input, what it must be and what it was, as ``scipy.integrate.solve_ivp`` does with
``t_span``, ``y0`` and its tolerances. Imports only numpy.
"""

import numpy as np

from .errors import InputError

RTOL_RANGE = (1e-14, 1e-2)


def _floats(name, value):
    if isinstance(value, str):
        raise InputError(f"{name}: expected numbers, got {value!r}")
    try:
        return np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise InputError(f"{name}: expected numbers, got {value!r}") from None


def rtol(value, name: str = "rtol") -> float:
    """A relative tolerance: a finite number in [1e-14, 1e-2].

    Parameters
    ----------
    value : float
        The tolerance given.
    name : str
        What to call it in the message.

    Returns
    -------
    float
    """
    lo, hi = RTOL_RANGE
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or not lo <= value <= hi:
        raise InputError(f"{name}: must be a number between {lo:g} and {hi:g}, got {value!r}")
    return float(value)


def positive_time(value, name: str) -> float:
    """A finite time > 0 [s], e.g. ``t_end`` or ``dt``.

    Parameters
    ----------
    value : float
        The time given [s].
    name : str
        What to call it in the message.

    Returns
    -------
    float
    """
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or not (
            np.isfinite(value) and value > 0):
        raise InputError(f"{name}: must be a finite time > 0 s, got {value!r}")
    return float(value)


def times(value, name: str = "t") -> np.ndarray:
    """Output times [s]: a 1-D array of at least one finite time, strictly increasing.

    Parameters
    ----------
    value : array_like, shape (n,)
        The times given [s].
    name : str
        What to call them in the message.

    Returns
    -------
    ndarray, shape (n,)
    """
    t = _floats(name, value)
    if t.ndim != 1 or len(t) == 0:
        raise InputError(f"{name}: expected a 1-D array of times, got shape {t.shape}")
    if not np.all(np.isfinite(t)):
        raise InputError(f"{name}: all times must be finite")
    steps = np.diff(t)
    if np.any(steps <= 0):
        k = int(np.flatnonzero(steps <= 0)[0])
        raise InputError(f"{name}: times must be strictly increasing; {name}[{k + 1}] = {float(t[k + 1])!r} s "
                         f"follows {name}[{k}] = {float(t[k])!r} s")
    return t


def vector(value, name: str, size: int) -> np.ndarray:
    """A finite vector of ``size`` numbers, e.g. q0 (9,) [rad, m] or a state (20,).

    Parameters
    ----------
    value : array_like, shape (size,)
        The vector given.
    name : str
        What to call it in the message.
    size : int
        The length it must have.

    Returns
    -------
    ndarray, shape (size,)
    """
    v = _floats(name, value)
    if v.shape != (size,):
        raise InputError(f"{name}: wrong shape; expected ({size},) instead of {v.shape}")
    if not np.all(np.isfinite(v)):
        raise InputError(f"{name}: all entries must be finite, got {v.tolist()}")
    return v


def torques(value, n_times: int, name: str = "torques") -> np.ndarray:
    """External torques [N m], each body's own axes: constant (2, 3) = (T1, T2), or a history
    (n_times, 6), one row per output time.

    Parameters
    ----------
    value : array_like, shape (2, 3) or (n_times, 6)
        The torques given [N m].
    n_times : int
        The number of output times.
    name : str
        What to call them in the message.

    Returns
    -------
    ndarray, shape (2, 3) or (n_times, 6)
    """
    u = _floats(name, value)
    if u.shape not in ((2, 3), (n_times, 6)):
        raise InputError(f"{name}: expected shape (2, 3) or ({n_times}, 6), got {u.shape}")
    if not np.all(np.isfinite(u)):
        raise InputError(f"{name}: all entries must be finite")
    return u


def coordinates(value, name: str, dim: int) -> np.ndarray:
    """q0 or qdot0 of a linear model with ``dim`` coordinates: ``dim`` finite numbers, or (with
    heavy cables, dim = 9 + 3n) the 9 body coordinates alone, the nodes' 3n then 0 (at their
    equilibrium, at rest). Returns shape (dim,)."""
    v = _floats(name, value)
    if v.shape not in ((9,), (dim,)):
        nodes = f" or ({dim},) (the 9 body coordinates, then 3 per cable node)" if dim > 9 else ""
        raise InputError(f"{name}: wrong shape; expected (9,){nodes} instead of {v.shape}")
    if not np.all(np.isfinite(v)):
        raise InputError(f"{name}: all entries must be finite, got {v.tolist()}")
    return np.r_[v, np.zeros(dim - len(v))]
