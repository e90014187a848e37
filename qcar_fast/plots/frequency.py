"""Frequency responses: transmissibility (Bode magnitude) panels."""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from qcar_fast.plots.common import LINESTYLES

TRANSMISSIBILITY_PANELS = (
    ("body_acc", "body acceleration |x1''/w|", "1/s^2"),
    ("susp_travel", "suspension travel |(x1 - x2)/w|", "-"),
    ("tire_load", "tire load |(Fs - F)/(Fs*w)|", "1/m"),
)


def transmissibility(
    f: np.ndarray,
    curves: Sequence[Mapping[str, np.ndarray]],
    labels: Sequence[str],
    wk: np.ndarray,
    title: str,
) -> Figure:
    """Bode magnitudes per road displacement of several combinations overlaid (linear model),
    one panel per quantity, log frequency and log magnitude; the ISO 2631-1 Wk weighting
    |Wk(f)| in its own panel below, on a linear scale (a second, linear axis in the log
    body-acceleration panel left a wide empty band), so each axis has one scale.

    Parameters
    ----------
    f : ndarray, shape (n,)
        Frequencies [Hz].
    curves : sequence of mapping
        Per combination, complex or magnitude arrays of shape (n,) under the keys of
        ``TRANSMISSIBILITY_PANELS`` (``frequency.transfer``).
    wk : ndarray, shape (n,)
        |Wk(f)| [-] (``iso2631.wk_magnitude``).
    """
    n = len(TRANSMISSIBILITY_PANELS)
    fig, axes = plt.subplots(n + 1, 1, figsize=(7.5, 9.4), sharex=True, height_ratios=(*([1.0] * n), 0.55),
                             layout="constrained")  # fmt: skip
    for ax, (key, name, u) in zip(axes, TRANSMISSIBILITY_PANELS, strict=False):
        for i, (curve, lab) in enumerate(zip(curves, labels, strict=True)):
            ax.loglog(f, np.abs(curve[key]), LINESTYLES[i % len(LINESTYLES)], linewidth=1.2, label=lab)
        ax.set_ylabel(f"{name} [{u}]", fontsize=8)
        ax.grid(alpha=0.3, which="both")
    weight_ax = axes[-1]
    weight_ax.semilogx(f, wk, color="0.3", linewidth=1.2, label="ISO 2631-1 Wk (bottom panel)")
    weight_ax.set_ylabel("weighting |Wk(f)| [-]", fontsize=8)
    weight_ax.set_ylim(0.0, 1.2)
    weight_ax.set_xlim(float(f[0]), float(f[-1]))
    weight_ax.grid(alpha=0.3, which="both")
    weight_ax.set_xlabel("frequency f [Hz]")
    handles, names = axes[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="outside lower center", ncol=2, fontsize=7, frameon=False)
    fig.suptitle(title, fontsize=10)
    return fig
