"""cablestation: dynamics of a spinning space station tied to a counterweight by elastic cables.

Start with ``import cablestation as cs``: ``cs.load_case("fig3")`` reads a case, and
``cs.Station(case)`` gives its equilibrium, linear model, modes and time responses (see
:mod:`cablestation.api`). The facade is imported on first use, so that ``import cablestation``
(and the command line's start-up) pays for neither numpy nor scipy until they are used; the
case reader is lazy as well, so that the core the FMU carries imports without it.

The model, and the equation numbers cited throughout, follow *Dynamics of a Spinning Space
Station with a Counterweight Connected by Multiple Cables* (authors and year are not given in
the text the project has; its newest reference is from 1968).
"""

from .errors import CablestationError, CaseError, ConvergenceError, InputError, NoEquilibriumError, SimulationError

_LAZY = {"Station": "api", "TimeResponse": "api", "Comparison": "api", "load_case": "caseio",
         "bundled_cases": "cases", "Body": "case", "Case": "case", "Scenario": "case", "Q_NAMES": "case"}

__all__ = ["Station", "TimeResponse", "Comparison", "load_case", "bundled_cases", "Body", "Case", "Scenario",
           "Q_NAMES", "CablestationError", "CaseError", "InputError", "ConvergenceError", "NoEquilibriumError",
           "SimulationError"]
__version__ = "0.1.0"


def __getattr__(name):
    if name in _LAZY:
        import importlib
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(_LAZY))
