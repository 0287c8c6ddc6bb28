"""The exception hierarchy: every error the library raises on purpose is one of these."""


class CablestationError(Exception):
    """Base class of all cablestation errors."""


class CaseError(CablestationError, ValueError):
    """A case (file, dict or FMU parameters) is invalid; ``problems`` lists every reason."""

    def __init__(self, problems, source=None):
        self.problems = list(problems)
        self.source = source
        where = f"{source}: " if source else ""
        if len(self.problems) == 1:
            msg = f"{where}{self.problems[0]}"
        else:
            msg = f"{where}{len(self.problems)} problems:\n" + "\n".join(f"  - {p}" for p in self.problems)
        super().__init__(msg)


class InputError(CablestationError, ValueError):
    """An input that is not a case is invalid: a tolerance, a time grid, an initial state, a
    torque history, a command-line option, an output path or a missing optional package. The
    message names the input, what was expected and what was given."""


class ConvergenceError(CablestationError, RuntimeError):
    """A solver gave up. The message says what it tried and what to change; ``history`` holds
    (iteration label, scaled residual) pairs and ``last_iterate`` the best iterate, shown by
    :meth:`details` (the CLI's ``--verbose``)."""

    def __init__(self, message, history, last_iterate):
        self.history = list(history)
        self.last_iterate = last_iterate
        super().__init__(message)

    def details(self):
        """The iteration history and the best iterate, one line each."""
        lines = [f"  {label}: scaled residual {r:.3e}" for label, r in self.history]
        if self.last_iterate is not None:
            lines.append("  best iterate: [" + ", ".join(f"{float(v):.6g}" for v in self.last_iterate) + "]")
        return "\n".join(lines)


class NoEquilibriumError(CablestationError, ValueError):
    """The design has no steady spin: the spin rate is at or beyond the centrifugal limit
    (``limit`` and ``Omega``, in rad/s), or a heavy cable is slack at the massless equilibrium
    (``limit`` and ``Omega`` None: no spin rate bounds that)."""

    def __init__(self, message, limit=None, Omega=None):
        self.limit, self.Omega = limit, Omega
        super().__init__(message)


class SimulationError(CablestationError, RuntimeError):
    """A time integration failed or reached a state where the model is undefined."""


class FmuBuildError(CablestationError):
    """The FMU could not be built (e.g. its native library did not compile or link)."""


class FmuBuildWarning(UserWarning):
    """The FMU was built, with a limitation the warning names (e.g. the Python-slave fallback,
    or no win64 binary)."""
