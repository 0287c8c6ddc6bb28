"""Defaults shared by the library's entries, the case reader, the FMU and the command line: plain
numbers (so that the command line can state them in its help without importing numpy) and the
user's cache folder."""

T_END = 300.0
"""End time of a scenario that sets none [s]."""
DT = 0.1
"""Output interval of a time response when none is given [s]."""
RTOL = 1e-10
"""Relative tolerance of the nonlinear integration when none is given."""
EQ_TOL = 1e-10
"""Relative tolerance of the equilibrium's force and torque balances (equilibrium.tolerances)."""
EQ_MAX_ITER = 50
"""Newton iterations allowed per Newton run of the equilibrium solver."""


def cache_dir():
    """The user's cache folder of cablestation: ``$CABLESTATION_CACHE_DIR``, else
    ``$XDG_CACHE_HOME/cablestation``, else ``~/.cache/cablestation`` (a ``pathlib.Path``)."""
    import os
    from pathlib import Path

    if os.environ.get("CABLESTATION_CACHE_DIR"):
        return Path(os.environ["CABLESTATION_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "cablestation"
