"""Figures: created, non-empty, labelled with units, titles naming what is held fixed."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest

from qcar_fast import analysis, plots
from qcar_fast.engine import SolverConfig
from qcar_fast.grid import GridSpec
from qcar_fast.model import ParameterError
from qcar_fast.plots import time_histories
from qcar_fast.simulate import simulate
from qcar_fast.sweep import write_grid


@pytest.fixture(scope="module")
def grid(tmp_path_factory: pytest.TempPathFactory) -> analysis.GridArrays:
    path = tmp_path_factory.mktemp("p") / "g.parquet"
    write_grid(
        GridSpec.from_strings({"mu": "35:45:3", "k1": "16000:24000:4", "b1": "1000:1800:5"}, 3),
        path,
        SolverConfig(t_end=0.5),
    )
    return analysis.load_grid(path)


def plots_nodes(mesh, nx: int, ny: int) -> np.ndarray:
    """The colour map's values at the grid's points: every plots.subcells(n)-th fine cell."""
    kx, ky = plots.subcells(nx), plots.subcells(ny)
    return np.asarray(mesh.get_array()).reshape((ny - 1) * ky + 1, (nx - 1) * kx + 1)[::ky, ::kx]


@pytest.mark.slow
def test_surface_labels_units_and_fixed_levels(grid: analysis.GridArrays, tmp_path: Path) -> None:
    fig = plots.surface(grid, "k1", "b1", "body_acc_rms", {"mu": 40.0})
    ax = fig.axes[0]
    assert ax.get_xlabel() == "suspension stiffness k1 [N/m]"
    assert ax.get_ylabel() == "suspension damping b1 [N*s/m]"
    assert fig.axes[1].get_ylabel() == "RMS body acceleration [m/s^2]"
    assert "mu = 40 kg" in ax.get_title() and "step_height = 0.1 m" in ax.get_title()
    assert "ms = " not in ax.get_title() and "stop_k" not in ax.get_title()  # the paper's values are not listed
    # the colour mesh holds the slice at mu = 40: rows follow b1, columns k1
    mesh = plots_nodes(ax.collections[0], 4, 5)
    np.testing.assert_array_equal(mesh, grid.metrics["body_acc_rms"][1].T)
    out = plots.save(fig, tmp_path / "s.png")
    assert out.stat().st_size > 10_000


@pytest.mark.slow
@pytest.mark.parametrize("suffix", [".svg", ".pdf"])
def test_vector_formats(grid: analysis.GridArrays, tmp_path: Path, suffix: str) -> None:
    fig = plots.surface(grid, "b1", "mu", "tire_load_ratio_peak", {"k1": 16000.0})
    assert plots.save(fig, tmp_path / f"s{suffix}").stat().st_size > 1000


def test_save_refuses_unknown_format_and_closes(grid: analysis.GridArrays, tmp_path: Path) -> None:
    fig = plots.effects(grid, ["body_acc_rms"])
    with pytest.raises(ParameterError, match=".png, .svg or .pdf"):
        plots.save(fig, tmp_path / "x.jpg")
    n = len(plt.get_fignums())
    plots.save(fig, tmp_path / "x.png")
    assert len(plt.get_fignums()) == n - 1


def test_effects_one_panel_per_metric(grid: analysis.GridArrays) -> None:
    metrics = ["body_acc_rms", "tire_rebound_peak", "settling_time"]
    fig = plots.effects(grid, metrics)
    visible = [ax for ax in fig.axes if ax.get_visible()]
    assert len(visible) == 3
    assert [ax.get_ylabel() for ax in visible] == [
        "RMS body acceleration [m/s^2]",
        "peak tire rebound deflection [m]",
        "settling time (2 %) [s]",
    ]
    assert all(len(ax.lines) == 3 for ax in visible)  # one curve per swept parameter
    plt.close(fig)


def _boxes_apart(fig, texts) -> None:
    """Each text's bounding box inside the figure and clear of every other."""
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    boxes = [(t.get_text(), t.get_window_extent(r)) for t in texts if t.get_visible() and t.get_text()]
    for name, box in boxes:
        assert box.x0 >= 0 and box.y0 >= 0 and box.x1 <= fig.bbox.width and box.y1 <= fig.bbox.height, name
    for i, (a, box_a) in enumerate(boxes):
        for b, box_b in boxes[i + 1 :]:
            assert not box_a.overlaps(box_b), (a, b)


@pytest.mark.slow
def test_effects_one_legend_the_default_level_and_labels_clear_of_the_title(grid: analysis.GridArrays) -> None:
    """Curves are divided by the level every figure holds (analysis.middle_level: k1 has 4 levels,
    the lower middle 18666.67 N/m); one legend for the figure; y labels clear of the title."""
    fig = plots.effects(grid, ["body_acc_rms", "tire_defl_rms", "susp_travel_peak", "tire_load_ratio_peak",
                               "body_acc_peak", "tire_rebound_peak"])  # fmt: skip
    assert len(fig.legends) == 1 and not any(ax.get_legend() for ax in fig.axes)
    names = [t.get_text() for t in fig.legends[0].get_texts()]
    assert names == ["mu / 40 kg", "k1 / 18670 N/m", "b1 / 1400 N*s/m"]
    k1 = fig.axes[0].lines[1]
    np.testing.assert_allclose(k1.get_xdata(), np.sort(grid.levels["k1"]) / np.sort(grid.levels["k1"])[1])
    assert k1.get_marker() == "o"  # 4 levels: marked
    assert "stop_k" not in fig._suptitle.get_text()  # paper defaults are not listed
    _boxes_apart(fig, [fig._suptitle, *(ax.yaxis.label for ax in fig.axes), *(ax.xaxis.label for ax in fig.axes)])
    plt.close(fig)


def test_effects_of_a_fine_grid_are_lines_without_markers() -> None:
    levels = {"k1": np.linspace(16000, 24000, 100), "b1": np.linspace(1000, 1800, 3)}
    z = np.add.outer(levels["k1"] / 1e4, levels["b1"] / 1e3)
    fine = analysis.GridArrays(("k1", "b1"), levels, {"speed": 20.0, "gd0": 256e-6}, {"body_acc_rms": z})
    fig = plots.effects(fine, ["body_acc_rms"])
    k1, b1 = fig.axes[0].lines
    assert k1.get_marker() in ("None", None, "") and b1.get_marker() == "o"
    assert k1.get_xdata()[49] == 1.0  # divided by the lower middle of 100 levels
    assert "ISO 8608 class C road, speed = 20 m/s" in fig._suptitle.get_text()
    plt.close(fig)


def test_pareto_marks_front_and_lift_off() -> None:
    rng = np.random.default_rng(0)
    x, y = rng.random(50), rng.random(50)
    lifts = rng.random(50) > 0.7
    front = analysis.pareto_mask(x, y)
    fig = plots.pareto(x, y, front, lifts, "body_acc_rms", "tire_load_ratio_peak")
    ax = fig.axes[0]
    labels = [t.get_text() for t in fig.legends[0].get_texts()]  # one figure legend, below the axes
    assert any("lift-off" in t for t in labels) and any("Pareto front" in t for t in labels)
    assert ax.get_xlabel().startswith("RMS body acceleration [m/s^2]")
    assert ax.get_ylabel().startswith("peak dynamic tire load / static load [-]")
    line = ax.lines[0]
    assert len(line.get_xdata()) == front.sum()
    plt.close(fig)


def test_histories_panels_and_lift_off_level() -> None:
    spec = GridSpec.from_strings({"k1": "16000,24000", "b1": "1400", "mu": "40"}, 3)
    t, runs = simulate(spec, SolverConfig(t_end=1.0))
    fig = plots.histories(t, runs, ["a", "b"], "title")
    labels = [ax.get_ylabel() for ax in fig.axes]
    assert labels == [  # the zoomed row (first 0.5 s of 1 s) names the quantities, the whole-run row repeats units
        "body acceleration x1'' [m/s^2]",
        "tire deflection x2 - w (< 0: compressed) [m]",
        "suspension travel x1 - x2 [m]",
        "body displacement x1 [m]",
        "wheel displacement x2 [m]",
        "[m/s^2]",
        "[m]",
        "[m]",
        "[m]",
        "[m]",
    ]
    assert all(ax.get_xlabel().startswith("time t [s]") for ax in fig.axes)
    # the road under the body, and the intervals in which a wheel is off the ground shaded in
    # every panel: exactly where a run says it is airborne, one legend entry for all
    road = [line for line in fig.axes[3].lines if line.get_label() == "road w"]
    assert len(road) == 1 and np.all(road[0].get_ydata() == 0.1)
    want = sum(len(time_histories._spans(t, r["airborne"])) for r in runs)
    assert want > 0
    for ax in fig.axes:
        assert len(ax.patches) == want
    first = min(time_histories._spans(t, runs[0]["airborne"]))
    assert t[np.argmax(runs[0]["airborne"])] == first[0]
    names = [text.get_text() for text in fig.legends[0].get_texts()]
    assert names == ["a", "b", plots.LIFT_LABELS["linear"] + " (darker: more runs)", "road w"]
    plt.close(fig)


def test_pareto_of_a_million_points_draws_density() -> None:
    rng = np.random.default_rng(1)
    x, y = rng.random(30_000), rng.random(30_000)
    lifts = x > 0.5
    fig = plots.pareto(x, y, analysis.pareto_mask(x, y), lifts, "body_acc_rms", "tire_defl_rms")
    ax = fig.axes[0]
    density = [c for c in ax.collections if c.get_gid() == "density"]
    assert len(density) == 1 and len(fig.axes) == 2  # one density image and its colourbar, no 30000 markers
    labels = [t.get_text() for t in fig.legends[0].get_texts()]
    assert any("lift-off" in t for t in labels)  # some lift off: the region is marked
    plt.close(fig)


def test_carpet_draws_lines_of_constant_a_and_b() -> None:
    a, b = np.array([1.0, 2.0, 3.0]), np.array([10.0, 20.0])
    x = a[:, None] + 0.1 * b[None, :]
    y = 1.0 / x
    fig = plots.carpet(x, y, a, b, ("body_acc_rms", "tire_defl_rms", "k1", "b1"), "t")
    ax = fig.axes[0]
    solid = [line for line in ax.lines if line.get_linestyle() == "-" and len(line.get_xdata()) == 2]
    dashed = [line for line in ax.lines if line.get_linestyle() == "--" and len(line.get_xdata()) == 3]
    assert len(solid) == 3 and len(dashed) == 2  # one line per level of each parameter
    np.testing.assert_array_equal(solid[1].get_xdata(), x[1, :])
    assert {t.get_text() for t in ax.texts} == {"k1 = 1", "2", "3", "b1 = 10", "20"}  # the first names it
    assert ax.get_xlabel().endswith("[m/s^2]")
    plt.close(fig)


def test_transmissibility_wk_in_its_own_linear_panel() -> None:
    """One scale per axis: the three log-log transmissibility panels and, below them, |Wk| on a
    linear axis of its own (no twin axis in the log body-acceleration panel)."""
    f = np.logspace(-1, 2, 50)
    curves = [{key: f * (i + 1) for key, _, _ in plots.TRANSMISSIBILITY_PANELS} for i in range(2)]
    fig = plots.transmissibility(f, curves, ["a", "b"], np.linspace(0.1, 1.0, 50), "title")
    axes = fig.axes
    assert len(axes) == len(plots.TRANSMISSIBILITY_PANELS) + 1
    positions = [tuple(np.round(ax.get_position().bounds, 6)) for ax in axes]
    assert len(set(positions)) == len(axes)  # no two axes drawn in the same panel
    assert [ax.get_yscale() for ax in axes] == ["log", "log", "log", "linear"]
    assert all(ax.get_xscale() == "log" for ax in axes)
    assert axes[-1].get_ylabel() == "weighting |Wk(f)| [-]" and axes[-1].get_ylim() == (0.0, 1.2)
    assert len(fig.legends) == 1 and [t.get_text() for t in fig.legends[0].get_texts()] == ["a", "b"]
    plt.close(fig)
