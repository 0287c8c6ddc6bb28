"""Design sweeps and Monte Carlo runs (docs/sweeps.md).

Each point builds its case (validated as any case is), solves the equilibrium (eq 27),
linearises (eq 87) and, with a scenario, runs it as :meth:`cablestation.api.Station.simulate`
does (winches and cuts included) and, unless winches or cuts act, the linear response too.
The driver runs the points on dask.distributed and keeps every result in a Parquet file; dask
and pyarrow are imported only where the driver and the Parquet files need them.

The modules, each importing only those listed before it:

- :mod:`~cablestation.sweep.spec`: the sweep file, its parameter grammar and its points;
- :mod:`~cablestation.sweep.metrics`: the result columns of a point;
- :mod:`~cablestation.sweep.fmu_engine`: a point through the FMU, with fmpy;
- :mod:`~cablestation.sweep.engines`: the engines' table and the runner of a chunk of points;
- :mod:`~cablestation.sweep.store`: the results on disk (Parquet);
- :mod:`~cablestation.sweep.progress`: the progress line;
- :mod:`~cablestation.sweep.driver`: the run on dask.distributed;
- :mod:`~cablestation.sweep.plot`: the figures of a results file.
"""

from .driver import SweepRun, run
from .engines import ENGINES, Engine, library_point, run_chunk
from .metrics import EQUILIBRIUM_COLUMNS, RESPONSE_COLUMNS, columns, equilibrium_metrics, response_metrics
from .plot import check_plot, plot
from .progress import Progress
from .spec import Parameter, Sweep, load_sweep, parse_parameter, sweep_from_dict
from .store import ResultStore, read_results

__all__ = ["ENGINES", "EQUILIBRIUM_COLUMNS", "RESPONSE_COLUMNS", "Engine", "Parameter", "Progress", "ResultStore",
           "Sweep", "SweepRun", "check_plot", "columns", "equilibrium_metrics", "library_point", "load_sweep",
           "parse_parameter", "plot", "read_results", "response_metrics", "run", "run_chunk", "sweep_from_dict"]
