"""cablestation: dynamics of a spinning space station tied to a counterweight by elastic cables."""

from .case import Q_NAMES, Body, Case, Scenario
from .errors import CablestationError, CaseError, ConvergenceError, SimulationError

__all__ = ["Body", "Case", "Scenario", "Q_NAMES", "CablestationError", "CaseError",
           "ConvergenceError", "SimulationError"]
__version__ = "0.1.0"
