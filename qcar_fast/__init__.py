"""qcar-fast: dense parameter sweeps of the 2-DOF quarter-car suspension.

The public API is re-exported here; see README.md for the command line.  The names load
lazily (PEP 562), so ``import qcar_fast`` and the console script start without numba or pyarrow:
a command that only reads files never pays for the compiler, and the signal handlers of
``_entry`` are in place before anything heavy is imported.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from qcar_fast._numba_env import prefer_wide_vectors
from qcar_fast._version import __version__

prefer_wide_vectors()  # before numba is first imported, by whichever module imports it

# public name -> module that defines it
_EXPORTS = {
    "Axis": "qcar_fast.grid",
    "GridSpec": "qcar_fast.grid",
    "Physics": "qcar_fast.engine",
    "SolverConfig": "qcar_fast.engine",
    "grid_table": "qcar_fast.sweep",
    "write_grid": "qcar_fast.sweep",
    "METRICS": "qcar_fast.metrics",
    "PAPER_AXES": "qcar_fast.model",
    "PARAMETERS": "qcar_fast.model",
    "ParameterError": "qcar_fast.model",
    "state_matrix": "qcar_fast.model",
    "evaluate": "qcar_fast.points",
    "evaluate_frequency": "qcar_fast.points",
    "open_grid": "qcar_fast.gridset",
}

if TYPE_CHECKING:  # pragma: no cover - for type checkers and IDEs
    from qcar_fast.engine import Physics, SolverConfig
    from qcar_fast.grid import Axis, GridSpec
    from qcar_fast.gridset import open_grid
    from qcar_fast.metrics import METRICS
    from qcar_fast.model import PAPER_AXES, PARAMETERS, ParameterError, state_matrix
    from qcar_fast.points import evaluate, evaluate_frequency
    from qcar_fast.sweep import grid_table, write_grid


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'qcar_fast' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])


__all__ = [
    "METRICS",
    "PAPER_AXES",
    "PARAMETERS",
    "Axis",
    "GridSpec",
    "ParameterError",
    "Physics",
    "SolverConfig",
    "__version__",
    "evaluate",
    "evaluate_frequency",
    "grid_table",
    "open_grid",
    "state_matrix",
    "write_grid",
]
