"""qcar-fast: dense parameter sweeps of the 2-DOF quarter-car suspension.

The public API is re-exported here; see README.md for the command line.
"""

from qcar_fast._numba_env import prefer_wide_vectors
from qcar_fast._version import __version__

prefer_wide_vectors()

from qcar_fast.grid import Axis, GridSpec, SolverConfig, grid_table, write_grid  # noqa: E402
from qcar_fast.model import (  # noqa: E402
    METRICS,
    PAPER_AXES,
    PARAMETERS,
    ParameterError,
    state_matrix,
)

__all__ = [
    "METRICS",
    "PAPER_AXES",
    "PARAMETERS",
    "Axis",
    "GridSpec",
    "ParameterError",
    "SolverConfig",
    "__version__",
    "grid_table",
    "state_matrix",
    "write_grid",
]
