"""Time histories, surfaces and the paper's report.md, checked on the Figure objects and the
Markdown text: one figure legend, lift-off shading, zoom, colour order, axis limits, the lift-off
contour, real default levels, notes that do not overprint, image links and number formats."""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.interpolate import RegularGridInterpolator
from typer.testing import CliRunner

from qcar_fast import analysis, plots
from qcar_fast import paper as paper_mod
from qcar_fast.cli import app
from qcar_fast.engine import Physics, SolverConfig
from qcar_fast.grid import GridSpec
from qcar_fast.model import G
from qcar_fast.simulate import simulate
from qcar_fast.sweep import write_grid


def plots_nodes(mesh, nx: int, ny: int) -> np.ndarray:
    """A surface's colour-map values at the grid's points: every plots.subcells(n)-th fine cell."""
    kx, ky = plots.subcells(nx), plots.subcells(ny)
    return np.asarray(mesh.get_array()).reshape((ny - 1) * ky + 1, (nx - 1) * kx + 1)[::ky, ::kx]


AXES = {"mu": "35:45:4", "k1": "16000:24000:4", "b1": "1000:1800:5"}  # mu: an even count of levels


def _runs_spans(t: np.ndarray, flag: np.ndarray) -> list[tuple[float, float]]:
    """Runs of True, by a plain loop (independent of plots.time_histories._spans)."""
    out, start = [], None
    for i, f in enumerate(flag):
        if f and start is None:
            start = i
        if not f and start is not None:
            out.append((t[start], t[i - 1]))
            start = None
    if start is not None:
        out.append((t[start], t[-1]))
    return out


# ---------------------------------------------------------------- time histories


@pytest.fixture(scope="module")
def step_runs() -> tuple[np.ndarray, list[dict]]:
    spec = GridSpec.from_strings({"k1": "24000,16000,20000", "b1": "1400", "mu": "40"}, 3)
    return simulate(spec, SolverConfig(t_end=1.5))


def test_histories_one_figure_legend_and_one_shading_entry(step_runs) -> None:
    t, runs = step_runs
    fig = plots.histories(t, runs, [f"k1 = {r['k1']:g}" for r in runs], "title", tire="linear")
    assert len(fig.legends) == 1 and all(ax.get_legend() is None for ax in fig.axes)
    names = [text.get_text() for text in fig.legends[0].get_texts()]
    assert sum("F <= 0" in n for n in names) == 1
    want = [s for r in runs for s in _runs_spans(t, r["airborne"])]
    assert len(want) >= 3  # every run of the paper's box lifts off
    for ax in fig.axes:  # every panel, both rows: one band per interval, exactly where F <= 0
        bands = sorted((p.get_x(), p.get_x() + p.get_width()) for p in ax.patches)
        np.testing.assert_allclose(bands, sorted(want))
        alpha = {p.get_alpha() for p in ax.patches}
        assert len(alpha) == 1 and 1 - (1 - alpha.pop()) ** 3 == pytest.approx(plots.LIFT_ALPHA)  # all 3 stacked
    plt.close(fig)


def test_histories_zoom_on_the_step_and_the_whole_run_below(step_runs) -> None:
    t, runs = step_runs
    fig = plots.histories(t, runs, ["a", "b", "c"], "title")
    n = len(plots.HISTORY_PANELS)
    top, bottom = fig.axes[:n], fig.axes[n : 2 * n]
    assert all(ax.get_xlim() == (0.0, plots.HISTORY_ZOOM) for ax in top)
    assert all(ax.get_xlim() == (0.0, 1.5) for ax in bottom)
    inside = t <= plots.HISTORY_ZOOM
    for ax, (key, _, _) in zip(top, plots.HISTORY_PANELS, strict=True):
        road = [r["w"][inside] for r in runs] if key in plots.ROAD_PANELS else []
        data = np.concatenate([r[key][inside] for r in runs] + road)
        lo, hi = ax.get_ylim()
        span = data.max() - data.min()
        assert lo <= data.min() and hi >= data.max()  # the zoomed data fit ...
        assert data.min() - lo <= 0.06 * span and hi - data.max() <= 0.06 * span  # ... tightly
    assert "compressed" in top[1].get_ylabel() and "< 0" in top[1].get_ylabel()
    plt.close(fig)


def test_histories_one_swept_parameter_on_a_sequential_map(step_runs) -> None:
    t, runs = step_runs  # k1 given as 24000, 16000, 20000
    fig = plots.histories(t, runs, [f"k1 = {r['k1']:g}" for r in runs], "title")
    lines = [line for line in fig.axes[0].lines]
    assert [line.get_label() for line in lines] == ["k1 = 16000", "k1 = 20000", "k1 = 24000"]
    cmap = plt.get_cmap("viridis")
    for line, frac in zip(lines, (0.0, 0.5, 1.0), strict=True):  # colour by value, map below its pale top
        want = cmap(plots.HISTORY_CMAP_TOP * frac)
        np.testing.assert_allclose(plt.matplotlib.colors.to_rgba(line.get_color()), want, atol=0.01)
    np.testing.assert_array_equal(lines[0].get_ydata(), runs[1]["body_acc"])  # 16000 is the second run
    plt.close(fig)


def _contrast_on_white(colour) -> float:
    """WCAG 2 contrast ratio of a colour against white."""
    c = np.asarray(plt.matplotlib.colors.to_rgb(colour))
    c = np.where(c <= 0.03928, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return 1.05 / (0.2126 * c[0] + 0.7152 * c[1] + 0.0722 * c[2] + 0.05)


@pytest.mark.slow
def test_histories_every_run_visible_labels_readable_and_the_wheel_plotted(step_runs) -> None:
    """Three runs of one parameter: each line at least 3:1 on white (the third was pale green);
    y labels at 9 pt inside the figure and apart; the wheel displacement x2 has its panel in both
    rows, with the road under it; the zoom window's ends are round numbers."""
    t, runs = step_runs
    fig = plots.histories(t, runs, [f"k1 = {r['k1']:g}" for r in runs], "title")
    n = len(plots.HISTORY_PANELS)
    assert all(_contrast_on_white(line.get_color()) >= 3.0 for line in fig.axes[0].lines)
    wheel = [ax for ax in fig.axes if "wheel displacement x2" in ax.get_ylabel() + ax.get_title()]
    assert len(wheel) == 2
    np.testing.assert_array_equal(wheel[0].lines[0].get_ydata(), runs[1]["x2"])  # k1 = 16000 first
    assert "road w" in [line.get_label() for line in wheel[0].lines]
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    labels = [ax.yaxis.label for ax in fig.axes[: 2 * n]]
    assert all(label.get_fontsize() >= 9 for label in labels)
    boxes = [label.get_window_extent(r) for label in labels]
    assert all(b.x0 >= 0 and b.y0 >= 0 and b.x1 <= fig.bbox.width and b.y1 <= fig.bbox.height for b in boxes)
    assert not any(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1 :])
    assert fig.axes[0].get_xlabel() == "time t [s], zoom: 0 to 0.5 s"
    plt.close(fig)
    spec = GridSpec.from_strings({"k1": "20000", "b1": "1400", "mu": "40"}, 3, Physics(road="bump"))
    t, runs = simulate(spec, SolverConfig(t_end=2.0))  # a 0.5 m bump at 10 m/s: the road changes until 0.05 s
    fig = plots.histories(t, runs, ["run"], "title")
    lo, hi = fig.axes[0].get_xlim()
    assert (lo, hi) == (0.0, 0.55) and fig.axes[0].get_xlabel() == "time t [s], zoom: 0 to 0.55 s"
    plt.close(fig)


def test_histories_default_cycle_when_two_parameters_vary() -> None:
    spec = GridSpec.from_strings({"k1": "16000,24000", "b1": "1000,1800", "mu": "40"}, 3)
    t, runs = simulate(spec, SolverConfig(t_end=1.0))
    fig = plots.histories(t, runs, list("abcd"), "title")
    assert [line.get_color() for line in fig.axes[0].lines] == ["C0", "C1", "C2", "C4"]  # red: lift-off only
    plt.close(fig)


def test_histories_colour_bar_for_many_runs_and_contact_wording() -> None:
    spec = GridSpec.from_strings({"k1": "16000:24000:8", "b1": "1400", "mu": "40"}, 3, Physics(tire="contact"))
    t, runs = simulate(spec, SolverConfig(t_end=1.0))
    assert all(np.min(r["tire_force"]) >= 0 for r in runs)
    fig = plots.histories(t, runs, [str(i) for i in range(8)], "title")  # tire inferred: contact
    names = [text.get_text() for text in fig.legends[0].get_texts()]
    assert names == [plots.LIFT_LABELS["contact"] + " (darker: more runs)", "road w"]  # runs: on the colour bar
    bars = [ax for ax in fig.axes if ax.get_ylabel() == plots.label("k1")]
    assert len(bars) == 1 and bars[0].get_ylim() == (16000.0, 24000.0)
    plt.close(fig)


def test_histories_no_zoom_on_a_road_that_keeps_changing() -> None:
    spec = GridSpec.from_strings({"k1": "20000", "b1": "1400", "mu": "40"}, 3, Physics(road="sine"))
    t, runs = simulate(spec, SolverConfig(t_end=2.0))
    fig = plots.histories(t, runs, ["run"], "title")
    assert len(fig.axes) == 5 and all(ax.get_xlim() == (0.0, 2.0) for ax in fig.axes)
    plt.close(fig)


# ---------------------------------------------------------------- surfaces


def _grid(tmp_path_factory: pytest.TempPathFactory, h: str) -> Path:
    path = tmp_path_factory.mktemp("s") / f"g{h}.parquet"
    write_grid(GridSpec.from_strings({**AXES, "step_height": h}, 3), path, SolverConfig(t_end=0.5))
    return path


@pytest.fixture(scope="module")
def crossing(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 0.05 m step: the peak tire load ratio crosses 1 inside every mu slice."""
    return _grid(tmp_path_factory, "0.05")


@pytest.fixture(scope="module")
def all_lift(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The paper's 0.1 m step: every combination lifts off (ratio > 1)."""
    return _grid(tmp_path_factory, "0.1")


def _lift_contours(ax: plt.Axes) -> list:
    return [c for c in ax.collections if c.get_gid() == "lift-off"]


def test_surface_axes_span_exactly_the_swept_range(crossing: Path) -> None:
    fig = plots.surface(analysis.load_grid(crossing), "k1", "b1", "body_acc_rms", {"mu": 35.0})
    ax = fig.axes[0]
    assert ax.get_xlim() == (16000.0, 24000.0) and ax.get_ylim() == (1000.0, 1800.0)
    plt.close(fig)


@pytest.mark.slow
def test_surface_cells_cover_the_swept_range_and_every_contour_is_labelled_inside(crossing: Path) -> None:
    """The colour is given at the grid's points (Gouraud shading: no half-width cells at the edges);
    each contour piece long enough for a label carries one, every label inside the frame and apart."""
    grid = analysis.load_grid(crossing)
    fig = plots.surface(grid, "k1", "b1", "body_acc_rms", {"mu": 35.0})
    ax = fig.axes[0]
    mesh = ax.collections[0]
    coords = mesh.get_coordinates()  # cell edges: from the first level to the last, nothing beyond
    k1, b1 = np.sort(grid.levels["k1"]), np.sort(grid.levels["b1"])
    assert (coords[0, 0, 0], coords[0, -1, 0]) == (k1[0], k1[-1])
    assert (coords[0, 0, 1], coords[-1, 0, 1]) == (b1[0], b1[-1])
    widths = np.diff(coords[0, :, 0])
    assert widths[0] <= widths[1] and widths.max() < (k1[-1] - k1[0]) / 50  # fine cells, no wide edge cell
    slice_ = grid.metrics["body_acc_rms"][0].T  # (b1, k1) at mu = 35
    np.testing.assert_array_equal(plots_nodes(mesh, len(k1), len(b1)), slice_)  # the file's values at the points
    values = np.asarray(mesh.get_array())
    assert slice_.min() <= values.min() and values.max() <= slice_.max()  # interpolated, never beyond
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    frame = ax.get_window_extent(r)
    labels = [t for t in ax.texts if t.get_visible()]
    assert len(labels) >= 3
    boxes = [t.get_window_extent(r) for t in labels]
    for box in boxes:
        assert frame.x0 <= box.x0 and box.x1 <= frame.x1 and frame.y0 <= box.y0 and box.y1 <= frame.y1
    assert not any(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1 :])
    (lines,) = [c for c in ax.collections if hasattr(c, "levels") and c.get_gid() is None]
    values = {t.get_text() for t in labels}
    long_levels = {plots.number(v, 3) for v, p in zip(lines.levels, lines.get_paths(), strict=True)
                   if len(p.vertices) > 1 and np.ptp(p.vertices[:, 0]) > 0.3 * 8000}  # fmt: skip
    assert long_levels <= values, (long_levels, values)
    plt.close(fig)


def test_surface_axis_labels_name_road_parameters(tmp_path: Path) -> None:
    path = tmp_path / "sine.parquet"
    spec = GridSpec.from_strings({"sine_freq": "0.5:5:4", "k1": "16000:24000:3"}, 3, Physics(road="sine"))
    write_grid(spec, path, SolverConfig(t_end=0.5))
    fig = plots.surface(analysis.load_grid(path), "sine_freq", "k1", "body_acc_rms")
    assert fig.axes[0].get_xlabel() == "sine road frequency f [Hz]"
    assert "sine_amplitude = 0.01 m" in fig.axes[0].get_title()  # the operating condition, always said
    assert "k2 = " not in fig.axes[0].get_title()
    plt.close(fig)


def test_lift_off_contour_where_the_load_ratio_crosses_one(crossing: Path) -> None:
    grid = analysis.load_grid(crossing)
    mu = float(grid.levels["mu"][2])
    ratio = grid.metrics["tire_load_ratio_peak"][2]  # (k1, b1) at that mu
    assert ratio.min() < 1 < ratio.max()
    fig = plots.surface(grid, "k1", "b1", "body_acc_rms", {"mu": mu})
    (boundary,) = _lift_contours(fig.axes[0])
    assert list(boundary.levels) == [1.0]
    (side,) = [c for c in fig.axes[0].collections if c.get_gid() == "lift-off side"]  # hatched, ratio >= 1
    assert side.levels[0] == 1.0 and side.levels[-1] == np.inf
    vertices = np.concatenate([p.vertices for p in boundary.get_paths() if len(p.vertices)])
    assert len(vertices) >= 2
    at_vertices = RegularGridInterpolator((grid.levels["k1"], grid.levels["b1"]), ratio)(vertices)
    np.testing.assert_allclose(at_vertices, 1.0, atol=1e-9)  # on the cell edges, linear = bilinear
    assert len(fig.legends) == 1 and "lift-off boundary" in fig.legends[0].get_texts()[0].get_text()
    plt.close(fig)


@pytest.mark.slow
def test_no_lift_off_contour_when_all_or_nothing_lifts_off(all_lift: Path) -> None:
    grid = analysis.load_grid(all_lift)
    assert grid.metrics["tire_load_ratio_peak"].min() > 1
    fig = plots.surface(grid, "k1", "b1", "body_acc_rms")
    ax = fig.axes[0]
    assert not [c for c in ax.collections if str(c.get_gid()).startswith("lift-off")] and not fig.legends
    assert "every combination shown lifts the wheel off" in ax.get_title()
    plt.close(fig)
    fig = plots.surface(analysis.load_grid(all_lift, ["body_acc_rms"]), "k1", "b1", "body_acc_rms")
    assert not _lift_contours(fig.axes[0]) and "lifts" not in fig.axes[0].get_title()  # no ratio column read
    plt.close(fig)


@pytest.mark.slow
def test_default_slice_is_a_real_grid_level(crossing: Path) -> None:
    grid = analysis.load_grid(crossing)
    levels = np.sort(grid.levels["mu"])  # 35, 38.33, 41.67, 45: no level at the centre 40
    fig = plots.surface(grid, "k1", "b1", "body_acc_rms")
    ax = fig.axes[0]
    assert f"mu = {levels[1]:.4g} kg (lower middle of 4 levels)" in ax.get_title()  # 4 digits: 38.33
    mesh = plots_nodes(ax.collections[0], 4, 5)
    np.testing.assert_array_equal(mesh, grid.metrics["body_acc_rms"][1].T)
    plt.close(fig)
    fig = plots.surface(grid, "mu", "b1", "body_acc_rms")  # k1: 4 levels as well
    k1 = np.sort(grid.levels["k1"])[1]  # 18666.67 N/m, held levels in 4 significant digits
    assert f"k1 = {round(k1, -1):.0f} N/m (lower middle of 4 levels)" in fig.axes[0].get_title()
    plt.close(fig)
    fig = plots.surface(grid, "k1", "mu", "body_acc_rms")  # b1: 5 levels, the middle one is 1400
    assert "b1 = 1400 N*s/m (middle of 5 levels)" in fig.axes[0].get_title()
    plt.close(fig)


def _overlap(a, b) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


@pytest.mark.slow
def test_notes_do_not_overprint_labels(crossing: Path) -> None:
    note = "nearest grid level used: mu=39 -> 38.3333, " * 3  # a long note that wraps
    fig = plots.surface(analysis.load_grid(crossing), "k1", "b1", "body_acc_rms", {"mu": 38 + 1 / 3}, note)
    fig.canvas.draw()
    ax = fig.axes[0]
    r = fig.canvas.get_renderer()
    title = ax.title.get_window_extent(r)
    assert "nearest grid level used" in ax.get_title()  # in the subtitle, not free text
    assert all(text is fig._suptitle for text in fig.texts)
    others = [ax.xaxis.label, ax.yaxis.label, fig._suptitle, *ax.get_xticklabels(), *ax.get_yticklabels()]
    assert not any(_overlap(title, t.get_window_extent(r)) for t in others if t.get_text())
    assert not _overlap(title, ax.get_window_extent(r))
    assert len(fig.legends) == 1  # the lift-off boundary's, below the axes
    legend = fig.legends[0].get_window_extent(r)
    assert not _overlap(legend, ax.xaxis.label.get_window_extent(r)) and not _overlap(legend, ax.get_window_extent(r))
    assert title.x0 >= 0 and title.x1 <= fig.bbox.width  # inside the figure
    plt.close(fig)


@pytest.mark.slow
def test_plot_surface_command_reads_the_ratio_and_defaults_to_a_level(
    crossing: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen = []
    real = plots.save

    def record(fig, path, force=False):
        seen.append((fig.axes[0].get_title(), len(_lift_contours(fig.axes[0]))))
        return real(fig, path, force)

    monkeypatch.setattr(plots, "save", record)
    runner = CliRunner()
    out = tmp_path / "s.png"
    result = runner.invoke(app, ["plot", "surface", str(crossing), "--out", str(out)])
    assert result.exit_code == 0, result.output
    result = runner.invoke(app, ["plot", "surface", str(crossing), "--at", "mu=39", "--out", str(out), "--force"])
    assert result.exit_code == 0 and "mu=39 -> 38.3333" in result.output
    (t0, n0), (t1, n1) = seen
    assert "mu = 38.33 kg (lower middle of 4 levels)" in t0 and n0 == 1
    assert "mu = 38.33 kg (nearest level to 39 kg)" in t1 and n1 == 1
    assert "38.3333" not in t1 and t1.count("38.33") == 1  # the snapped level said once, in 4 digits


# ---------------------------------------------------------------- report.md


@pytest.fixture(scope="module")
def paper(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("r") / "paper"
    paper_mod.make_paper(out)
    return out


@pytest.mark.slow
def test_report_embeds_every_figure_it_writes(paper: Path) -> None:
    text = (paper / "report.md").read_text()
    links = re.findall(r"!\[[^\]]+\]\(([^)]+)\)", text)
    assert links and all(not Path(link).is_absolute() and (paper / link).is_file() for link in links)
    assert {p.name for p in paper.glob("*.png")} == set(links)


@pytest.mark.slow
def test_report_numbers_as_engineers_write_them(paper: Path) -> None:
    text = (paper / "report.md").read_text()
    assert not re.search(r"\d[eE][+-]?\d", text)  # no 1.6e+04, no 6.2e-06
    for words in ("k2 = 170000 N/m", "{16000, 20000, 24000} N/m", "{1000, 1400, 1800} N·s/m", "{35, 40, 45} kg"):
        assert words in text
    assert "ideal 0.1 m step" in text and "1400 N·s/m" in text and "40 kg" in text
    assert "| 16000 | 1000 | 35 |" in text  # the metrics table


def test_report_one_road_holding_metric(paper: Path) -> None:
    text = (paper / "report.md").read_text()
    assert f"**Road holding** is measured by one metric throughout the step study, `{paper_mod.ROAD_HOLDING}`" in text
    assert "tire_rebound_peak" not in text
    assert (paper / f"surface_{paper_mod.ROAD_HOLDING}.png").is_file()
    # the load ratio only as the lift-off test, never as a ranking column of the effect tables
    assert not re.search(r"^\| `tire_load_ratio_peak`", text, flags=re.M)


def test_report_iso8608_view_draws_issue_9s_conflict(paper: Path) -> None:
    text = (paper / "report.md").read_text()
    view = text[text.index("## On a random road") :]
    df = pd.read_parquet(paper / "paper_iso8608_C.parquet")
    # with b2 = 0 the dynamic tire load is k2*(x2 - w): the ratio is k2*tire_defl_rms/Fs, Fs = (ms + mu)*g
    np.testing.assert_allclose(df.tire_load_ratio_rms, df.k2 * df.tire_defl_rms / ((df.ms + df.mu) * G), rtol=1e-9)
    assert "| `tire_load_ratio_rms` [-] | " + paper_mod._fmt(df.tire_load_ratio_rms.min()) in view
    assert "k2·`tire_defl_rms`/Fs" in view and "orders the cases as `tire_defl_rms` does at a given mu" in view
    assert "draws `body_acc_wk_rms` against `tire_load_ratio_rms`" in view
    # the front of the mu = 40 kg slice, by brute force over its 9 cases
    held = df[df.mu == 40.0].sort_values(["k1", "b1"])
    x, y = held.body_acc_wk_rms.to_numpy(), held.tire_load_ratio_rms.to_numpy()
    dominated = [
        any(x[j] <= x[i] and y[j] <= y[i] and (x[j], y[j]) != (x[i], y[i]) for j in range(9)) for i in range(9)
    ]
    want = [f"{k1:g}/{b1:g}" for k1, b1, d in zip(held.k1, held.b1, dominated, strict=True) if not d]
    assert f"Pareto front ({len(want)} of 9 cases, k1/b1 in N/m and N·s/m: {', '.join(want)})" in view
    grip = df.loc[df.tire_load_ratio_rms.idxmin()]
    assert f"road holding is best at k1 = {grip.k1:g} N/m, b1 = {grip.b1:g} N·s/m, mu = {grip.mu:g} kg" in view


def _template(sentence: str) -> str:
    """A sentence with its numbers, quoted names and parameter names replaced: its form."""
    s = re.sub(r"`[^`]*`", "M", sentence)
    s = re.sub(r"\b(k1|b1|mu|ms|k2|b2)\b", "P", s)
    s = re.sub(r"[+-]?\d+(\.\d+)?%?", "N", s)
    return " ".join(s.split()[:6])


def test_report_varies_its_sentences(paper: Path) -> None:
    text = (paper / "report.md").read_text()
    prose = [line for line in text.splitlines() if line and not line.startswith(("|", "#", "!", "- "))]
    sentences = [s for line in prose for s in re.split(r"(?<=[.?!])\s+(?=[A-Z])", line)]
    forms = [_template(s) for s in sentences]
    assert len(forms) > 15
    for i in range(len(forms) - 2):
        assert not forms[i] == forms[i + 1] == forms[i + 2], sentences[i : i + 3]
    items = [line for line in text.splitlines() if "; " in line and not line.startswith("|")]
    for line in items:  # within a sentence, no clause form repeated three times in a row either
        clauses = [_template(c) for c in line.split("; ")]
        assert not any(clauses[i] == clauses[i + 1] == clauses[i + 2] for i in range(len(clauses) - 2)), line


def test_quantity_and_number() -> None:
    assert paper_mod.quantity(16000, "N/m") == "16000 N/m"
    assert paper_mod.quantity(1400, "N*s/m") == "1400 N·s/m"
    assert paper_mod.quantity(40, "kg") == "40 kg" and paper_mod.quantity(0.1, "m") == "0.1 m"
    assert paper_mod.quantity(1e6, "N/m") == "1000000 N/m" and paper_mod.quantity(2.5e-5, "m") == "0.000025 m"
    assert paper_mod.quantity(2.25, "m/s^2") == "2.25 m/s²" and paper_mod.quantity(1.5, "1") == "1.5"
    assert plots.number(40.05050505) == "40.0505" and plots.number(float("nan")) == "n/a"


@settings(max_examples=200, deadline=None)
@given(st.floats(min_value=-1e12, max_value=1e12, allow_nan=False).filter(lambda v: v == 0 or abs(v) > 1e-12))
def test_number_is_g_without_exponent(value: float) -> None:
    text = plots.number(value)
    assert "e" not in text.lower()
    want = float(f"{value:.6g}") if value != int(value) or abs(value) >= 1e15 else float(int(value))
    assert float(text) == pytest.approx(want, rel=1e-12, abs=0)


@pytest.mark.slow
def test_simulate_plot_command_names_the_tire(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    seen = []
    real = plots.save

    def record(fig, path, force=False):
        seen.append(([t.get_text() for t in fig.legends[0].get_texts()], len(fig.legends), len(fig.axes)))
        return real(fig, path, force)

    monkeypatch.setattr(plots, "save", record)
    args = ["simulate", "--road", "bump", "--bump-height=-0.05", "--speed", "8", "--tire", "contact"]
    result = CliRunner().invoke(app, [*args, "--plot", str(tmp_path / "b.png")])
    assert result.exit_code == 0, result.output
    ((names, n_legends, n_axes),) = seen
    assert n_legends == 1 and n_axes == 2 * len(plots.HISTORY_PANELS)  # a bump changes the road once: zoom, whole run
    assert plots.LIFT_LABELS["contact"] in names and "road w" in names


@pytest.mark.slow
def test_simulate_plot_title_lists_the_road_and_what_differs_from_the_paper(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    seen = []
    real = plots.save
    monkeypatch.setattr(plots, "save", lambda fig, path, force=False: (seen.append(fig._suptitle.get_text()),
                                                                       real(fig, path, force))[1])  # fmt: skip
    args = ["simulate", "--road", "bump", "--bump-height=-0.05", "--k1", "16000,20000", "--t-end", "0.5"]
    result = CliRunner().invoke(app, [*args, "--plot", str(tmp_path / "h.png")])
    assert result.exit_code == 0, result.output
    (title,) = seen
    assert title.startswith("Bump road, linear tire (bump_height = -0.05 m") and "mu = 40 kg" in title
    assert "ms = " not in title and "k2 = " not in title and "b2 = " not in title  # the paper's values
