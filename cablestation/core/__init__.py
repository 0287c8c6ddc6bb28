"""The compiled core: everything the FMU computes, in one numba-compatible source.

Plain functions on flat float64 arrays that the caller owns, numpy and math only, no
exceptions on any path they are meant to reach: failures are status codes. Each runs as plain
Python (the reference it is tested against is the numpy statement in the modules above this
package), compiled by numba in-process (:mod:`cablestation.compiled`), or compiled to a native
library that the FMU carries (:mod:`cablestation.core.native`).

- :mod:`.kernel`: DOP853 with dense output and slack kinks, the RHS (eqs 1-15), the outputs
  of one state.
"""
