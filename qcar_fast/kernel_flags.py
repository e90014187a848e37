"""The compile-time switches of the sweep and trajectory kernels (``kernels.cpu``), as one named
tuple.

Outside the kernels package and free of numpy and numba, so the engine builds the flags of a run
(``engine.Physics.kernel_flags``) without importing any kernel module (reading commands load
neither); ``kernels.cpu`` compiles one entry point per distinct value.
"""

from __future__ import annotations

from collections import namedtuple

from qcar_fast.laws import OPTIONAL_LAWS

# The fixed switches, then one per optional force law (``laws.OPTIONAL_LAWS``, in its order).
_FIELDS = ("contact", "asym", "stop", "road", "iso", "located", "damper", *OPTIONAL_LAWS)
_DEFAULTS = (False, False, False, False, False, False, "passive", *(False for _ in OPTIONAL_LAWS))
DAMPER_KINDS = ("passive", "curve", "skyhook", "groundhook")


class KernelFlags(namedtuple("KernelFlags", _FIELDS, defaults=_DEFAULTS)):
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
    damper : str
        The damper law other than b1 and r (``model.DAMPER_AXES``): "passive" (b1 and r, with
        ``asym``), "curve" (a measured curve), "skyhook" or "groundhook".
    cubic, topout, ... : bool
        One per optional force law (``laws.OPTIONAL_LAWS``): the bump stop's cubic term
        stop_k3*d^3, the top-out stop.
    """

    __slots__ = ()

    @property
    def semi(self) -> bool:
        """A semi-active damper (skyhook or groundhook)."""
        return self.damper in ("skyhook", "groundhook")

    @property
    def curve(self) -> bool:
        """A measured damper curve."""
        return self.damper == "curve"

    def canonical(self) -> KernelFlags:
        """The same flags as plain booleans and a known damper name (one cache key per kernel)."""
        if self.damper not in DAMPER_KINDS:
            raise ValueError(f"unknown damper law {self.damper!r}")
        return KernelFlags(*(v if k == "damper" else bool(v) for k, v in zip(self._fields, self, strict=True)))


PAPER_LAWS = KernelFlags()  # every flag off: the paper's linear laws on the step road, basic metrics
