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
    """Newton-Raphson did not converge; ``history`` holds (iteration, residual norm) pairs."""

    def __init__(self, message, history, last_iterate):
        self.history = history
        self.last_iterate = last_iterate
        lines = "\n".join(f"  iteration {i}: residual {r:.3e}" for i, r in history)
        last = ", ".join(f"{float(v):.6g}" for v in last_iterate)
        super().__init__(f"{message}\n{lines}\n  last iterate: [{last}]")


class SimulationError(CablestationError, RuntimeError):
    """A time integration failed or reached a state where the model is undefined."""
