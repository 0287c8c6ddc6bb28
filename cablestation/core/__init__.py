"""The compiled core: everything the FMU computes, in one numba-compatible source.

Plain functions on flat float64 arrays that the caller owns, numpy and math only, no
exceptions on any path they are meant to reach: failures are status codes. Each runs as plain
Python (the reference it is tested against is the numpy statement in the modules above this
package), compiled by numba in-process (:mod:`cablestation.compiled`), or compiled to a native
library that the FMU carries (:mod:`cablestation.core.native`).

- :mod:`.kernel`: DOP853 with dense output and slack kinks, the RHS (eqs 1-15), the outputs
  of one state.
- :mod:`.design`: a design's parameters and their checks, the kernel's flat parameters, the
  steady-spin equilibrium (eqs 26-67), the initial state and the integrator's tolerances.
- :mod:`.linear`: M, C, K, B_u, B_l (eqs 68-87), the linear model's exact step, a linear
  state's outputs.
- :mod:`.invariants`: energy, angular momentum, winch power and l0 of one state.
- :mod:`.instance`: one FMU instance in one block of doubles, and the operations on it (the
  native FMU's entry).
"""
