"""A grid file as the field's container for gridded results: an ``xarray.Dataset`` with one
dimension per swept axis, its levels as coordinates, units and descriptions in attrs.

``open_grid(path).to_xarray()`` reads the file through ``analysis.load_grid`` (which checks that
the rows are the grid its metadata describes) one metric column at a time; the Dataset holds
every metric asked for in memory (8 bytes a row each), so it is for grids that fit.  Nothing
here computes or writes.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from qcar_fast import analysis, store
from qcar_fast.model import PARAMETERS


@dataclass(frozen=True)
class GridFile:
    """An opened grid file (a ``grid`` or ``frequency`` Parquet file, or a dataset folder)."""

    path: Path

    @property
    def metrics(self) -> tuple[str, ...]:
        names = store.read_schema(self.path).names
        return tuple(n for n in names if n not in PARAMETERS)

    def to_xarray(self, metrics: Sequence[str] | None = None) -> Any:
        """The grid as an ``xarray.Dataset``: dims = the swept axes (grid order), coords = their
        levels (and the fixed parameters as scalar coords), data_vars = the metrics; ``units``
        and ``description`` attrs on each, the run description as JSON in ``attrs["qcar_fast"]``.

        ``ds.body_acc_rms.sel(mu=40, method="nearest").plot()`` draws a slice.
        """
        from qcar_fast.design import require

        xr = require("xarray")
        names = list(metrics) if metrics else list(self.metrics)
        grid = analysis.load_grid(self.path, names)
        schema = store.read_schema(self.path)

        def attrs(name: str) -> dict[str, str]:
            meta = schema.field(name).metadata or {}
            return {"units": meta.get(b"unit", b"").decode(), "description": meta.get(b"description", b"").decode()}

        coords: dict[str, Any] = {p: (p, np.asarray(grid.levels[p]), attrs(p)) for p in grid.swept}
        coords |= {p: ((), v, attrs(p)) for p, v in grid.fixed.items() if p in schema.names}
        data = {}
        for m in names:
            values = np.asarray(grid.metrics[m])
            data[m] = (grid.swept, values, attrs(m))
        run = store.read_run(self.path)
        return xr.Dataset(
            data, coords=coords, attrs={"qcar_fast": json.dumps(run, sort_keys=True), "source": str(self.path)}
        )


def open_grid(path: str | Path) -> GridFile:
    """A grid file or dataset, to read as an xarray Dataset (``GridFile.to_xarray``)."""
    path = Path(path)
    store.read_run(path)  # a qcar-fast file, or one line saying why not
    return GridFile(path)
