"""The compile-time switches of the sweep and trajectory kernels (``kernels.cpu``), as one named
tuple.

Outside the kernels package and free of numpy and numba, so the engine builds the flags of a run
(``engine.Physics.kernel_flags``) without importing any kernel module (reading commands load
neither); ``kernels.cpu`` compiles one entry point per distinct value.
"""

from __future__ import annotations

from typing import NamedTuple


class KernelFlags(NamedTuple):
    """Which optional parts a kernel entry point is compiled with (every one off: the paper's
    linear kernel, operation for operation).

    Parameters
    ----------
    contact : bool
        Tire that can leave the ground (laws.py's L3) instead of the glued tire (L2).
    asym : bool
        Damper with a rebound ratio != 1 (L4).
    stop : bool
        Bump stop (L5).
    road : bool
        A road given by stage tables (``road.Road.stage_table``) instead of the ideal step.
    iso : bool
        The ISO 2631-1 weighted metrics (the Wk filter on the body acceleration).
    located : bool
        Switch-located RK4: a step in which a lane crosses a switch of its laws is taken again,
        split at the crossing (float64 only).
    """

    contact: bool = False
    asym: bool = False
    stop: bool = False
    road: bool = False
    iso: bool = False
    located: bool = False


PAPER_LAWS = KernelFlags()  # every flag off: the paper's linear laws on the step road, basic metrics
