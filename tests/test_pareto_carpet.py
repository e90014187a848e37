"""The conflict diagram (``plot pareto``, ``plot carpet``) and frequency-only columns in
``plot surface``, ``plot effects`` and ``sensitivity``.

Figures are inspected as Figure objects (captured from ``plots.save``); numbers are checked
against independent recomputations: an O(n^2) brute-force Pareto front, rows selected with
pandas, the modes from ``numpy.linalg.eigvals`` of each combination's state matrix, and a
pandas group-by ANOVA.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pyarrow.parquet as pq
import pytest
from matplotlib.colors import LogNorm, to_rgba
from scipy.special import erfc
from typer.testing import CliRunner

from qcar_fast import analysis, frequency, plots
from qcar_fast.analysis import pareto
from qcar_fast.cli import app
from qcar_fast.engine import Physics, SolverConfig
from qcar_fast.grid import GridSpec
from qcar_fast.sweep import write_grid

runner = CliRunner()
RED = to_rgba(plots.LIFT_OFF_COLOUR)


# --- independent references ---------------------------------------------------------------------


def brute_front(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Not dominated (both minimised), by comparing every pair: O(n^2)."""
    n = len(x)
    keep = np.ones(n, dtype=bool)
    for i in range(n):
        for j in range(n):
            if j != i and x[j] <= x[i] and y[j] <= y[i] and (x[j] < x[i] or y[j] < y[i]):
                keep[i] = False
                break
    return keep


def brute_front_chunked(x: np.ndarray, y: np.ndarray, chunk: int = 500) -> np.ndarray:
    """``brute_front`` by comparing every pair, vectorised in chunks of rows (for 10^4-10^5 points)."""
    keep = np.empty(len(x), dtype=bool)
    for s in range(0, len(x), chunk):
        xi, yi = x[s : s + chunk, None], y[s : s + chunk, None]
        dominated = (x[None, :] <= xi) & (y[None, :] <= yi) & ((x[None, :] < xi) | (y[None, :] < yi))
        keep[s : s + chunk] = ~dominated.any(axis=1)
    return keep


def eig_modes(ms: float, mu: float, k1: float, k2: float, b1: float, b2: float) -> tuple[float, float]:
    """(body, wheel) natural frequencies [Hz]: |lambda|/(2 pi) of the slower and the faster
    complex pole pair of the quarter car's state matrix (states x1, v1, x2, v2; road w = 0)."""
    a = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [-k1 / ms, -b1 / ms, k1 / ms, b1 / ms],
            [0.0, 0.0, 0.0, 1.0],
            [k1 / mu, b1 / mu, -(k1 + k2) / mu, -(b1 + b2) / mu],
        ]
    )
    lam = np.linalg.eigvals(a)
    upper = sorted(lam[lam.imag > 0], key=abs)
    assert len(upper) == 2  # both modes underdamped on these grids
    return abs(upper[0]) / (2 * math.pi), abs(upper[1]) / (2 * math.pi)


def strip_units(frame: pd.DataFrame) -> pd.DataFrame:
    return frame.rename(columns=lambda c: c.split(" [")[0])


def colours(fig: plt.Figure) -> list[tuple[float, ...]]:
    """Every face, edge, line and text colour drawn in the figure's axes."""
    out: list[tuple[float, ...]] = []
    for ax in fig.axes:
        for c in ax.collections:
            out += [tuple(v) for v in np.atleast_2d(c.get_facecolor())]
            out += [tuple(v) for v in np.atleast_2d(c.get_edgecolor())]
        out += [to_rgba(line.get_color()) for line in ax.lines]
        out += [to_rgba(line.get_markerfacecolor()) for line in ax.lines if line.get_marker() not in (None, "None")]
        out += [to_rgba(t.get_color()) for t in ax.texts]
    return out


def has_red(fig: plt.Figure) -> bool:
    return any(np.allclose(c[:3], RED[:3]) for c in colours(fig) if len(c) == 4 and c[3] > 0)


def by_gid(fig: plt.Figure, gid: str) -> list:
    return [a for a in fig.axes[0].get_children() if a.get_gid() == gid]


# --- fixtures -----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def small_grid(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """24 combinations: mu at 2 levels, k1 at 3, b1 at 4 (step road, every wheel lifts off)."""
    path = tmp_path_factory.mktemp("pc") / "g.parquet"
    spec = GridSpec.from_strings({"mu": "35,45", "k1": "16000:24000:3", "b1": "1000:1800:4"}, 3)
    write_grid(spec, path, SolverConfig(t_end=0.5))
    return path


@pytest.fixture(scope="module")
def freq_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """60 combinations in closed form on an ISO 8608 class C road at 20 m/s: mu 3, k1 4, b1 5."""
    path = tmp_path_factory.mktemp("pcf") / "f.parquet"
    physics = Physics(road="iso8608", road_class="C")
    spec = GridSpec.from_strings(
        {"mu": "35:45:3", "k1": "16000:24000:4", "b1": "1000:1800:5", "speed": "20"}, 3, physics
    )
    frequency.write_frequency(spec, path, command="test")
    return path


@pytest.fixture
def captured(monkeypatch: pytest.MonkeyPatch) -> list[plt.Figure]:
    """The figures the CLI saves, kept open for inspection."""
    figures: list[plt.Figure] = []
    real_savefig = plt.Figure.savefig

    def save(fig: plt.Figure, path: str | Path, force: bool = False) -> Path:
        figures.append(fig)
        real_savefig(fig, path)
        return Path(path)

    monkeypatch.setattr(plots, "save", save)
    yield figures
    for fig in figures:
        plt.close(fig)


def invoke(args: list[str]) -> str:
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    return result.output


# --- plot pareto --------------------------------------------------------------------------------


@pytest.mark.slow
def test_pareto_carpet_has_one_line_per_level_through_the_slice(
    small_grid: Path, tmp_path: Path, captured: list
) -> None:
    df = pd.read_parquet(small_grid)
    out = str(tmp_path / "p.png")  # mu held at 45 (the default level is analysis.middle_level's, tested apart)
    invoke(["plot", "pareto", str(small_grid), "--y", "tire_load_ratio_peak", "--at", "mu=45", "--out", out])
    fig = captured[0]
    k1_lines, b1_lines = by_gid(fig, "carpet:k1"), by_gid(fig, "carpet:b1")
    assert len(k1_lines) == 3 and len(b1_lines) == 4  # the grid's levels
    held = df[df.mu == 45.0]
    for line, k1 in zip(k1_lines, sorted(df.k1.unique()), strict=True):
        want = held[held.k1 == k1].sort_values("b1")
        np.testing.assert_array_equal(line.get_xdata(), want.body_acc_rms)
        np.testing.assert_array_equal(line.get_ydata(), want.tire_load_ratio_peak)
    for line, b1 in zip(b1_lines, sorted(df.b1.unique()), strict=True):
        want = held[held.b1 == b1].sort_values("k1", ascending=False)
        np.testing.assert_array_equal(line.get_xdata(), want.body_acc_rms)
    carpet_labels = {t.get_text() for t in fig.axes[0].texts if str(t.get_gid()).startswith("carpet-label")}
    assert carpet_labels == {
        "k1 = 16000",
        "20000",
        "24000",
        "b1 = 1000",
        "1270",
        "1530",
        "1800",
    }  # to a tenth of the step
    assert "at mu = 45 kg" in fig.axes[0].get_title()


@pytest.mark.slow
def test_pareto_labels_points_on_small_grids_only(small_grid: Path, tmp_path: Path, captured: list) -> None:
    df = pd.read_parquet(small_grid)
    invoke(["plot", "pareto", str(small_grid), "--out", str(tmp_path / "p.png")])
    texts = {t.get_text() for t in by_gid(captured[0], "point-label")}
    assert texts == {f"{r.k1:g}/{r.b1:g}/{r.mu:g}" for r in df.itertuples()}  # one per point, k1/b1/mu
    assert "points: k1 / b1 / mu [N/m / N*s/m / kg]" in captured[0].axes[0].get_title()
    rng = np.random.default_rng(3)
    x, y = rng.random(31), rng.random(31)
    fig = plots.pareto(x, y, analysis.pareto_mask(x, y), None, "body_acc_rms", "tire_defl_rms", labels=["a"] * 31)
    assert by_gid(fig, "point-label") == []  # above LABEL_MAX_POINTS: no labels
    plt.close(fig)


def test_pareto_colourbar_for_density_on_large_grids_and_not_on_small() -> None:
    g = np.linspace(0.0, 1.0, 200)
    kk, bb = np.meshgrid(g, g)
    x, y = kk.ravel(), 0.7 * bb.ravel() + 0.3 * kk.ravel()  # a sheared regular grid, 40000 points
    fig = plots.pareto(x, y, analysis.pareto_mask(x, y), None, "body_acc_rms", "tire_defl_rms")
    assert len(fig.axes) == 2 and "combinations per hexagon" in fig.axes[1].get_ylabel()
    (density,) = by_gid(fig, "density")
    assert isinstance(density.norm, LogNorm)
    assert density.get_array().sum() == len(x)  # every point in one hexagon
    # no moire: inside the cloud every hexagon holds about as many points (a 300-bin histogram
    # of the same points, the earlier view, leaves stripes of empty bins)
    centres, counts = density.get_offsets(), density.get_array()
    u, v = centres[:, 0], (centres[:, 1] - 0.3 * centres[:, 0]) / 0.7
    inner = counts[(u > 0.1) & (u < 0.9) & (v > 0.1) & (v < 0.9)]
    assert inner.min() > 0.7 * inner.max() and inner.std() / inner.mean() < 0.15
    old, _, _ = np.histogram2d(x, y, bins=300)
    assert (old[100:200, 150:200] == 0).mean() > 0.3  # the test can fail: the old bins do show it
    plt.close(fig)
    small = plots.pareto(
        x[:500], y[:500], analysis.pareto_mask(x[:500], y[:500]), None, "body_acc_rms", "tire_defl_rms"
    )
    assert len(small.axes) == 1 and by_gid(small, "density") == []
    plt.close(small)


@pytest.mark.slow
@pytest.mark.parametrize("n", [24, 30_000])
def test_pareto_red_only_where_some_but_not_all_lift_off(n: int) -> None:
    rng = np.random.default_rng(n)
    x, y = rng.random(n), rng.random(n)
    front = analysis.pareto_mask(x, y)
    for lifts, sentence in ((np.ones(n, bool), "every one of the"), (np.zeros(n, bool), "no combination lifts")):
        fig = plots.pareto(x, y, front, lifts, "body_acc_rms", "tire_load_ratio_peak")
        assert not has_red(fig)
        assert sentence in fig.axes[0].get_title()
        plt.close(fig)
    fig = plots.pareto(x, y, front, x > 0.5, "body_acc_rms", "tire_load_ratio_peak")
    assert has_red(fig)
    assert any("lift-off" in t.get_text() for t in fig.legends[0].get_texts())
    plt.close(fig)


@pytest.mark.slow
@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_pareto_data_file_equals_a_brute_force_front(small_grid: Path, tmp_path: Path, suffix: str) -> None:
    data = tmp_path / f"d{suffix}"
    text = invoke(["plot", "pareto", str(small_grid), "--y", "tire_load_ratio_peak", "--out", str(tmp_path / "p.png"),
                   "--data", str(data)])  # fmt: skip
    df = pd.read_parquet(small_grid)
    got = strip_units(pd.read_csv(data)) if suffix == ".csv" else pd.read_parquet(data)
    assert list(got.columns) == ["mu", "k1", "b1", "body_acc_rms", "tire_load_ratio_peak", "on_front", "lifts_off"]
    for c in ("mu", "k1", "b1", "body_acc_rms", "tire_load_ratio_peak", "lifts_off"):
        np.testing.assert_array_equal(got[c].to_numpy(), df[c].to_numpy(), err_msg=c)
    want = brute_front(df.body_acc_rms.to_numpy(), df.tire_load_ratio_peak.to_numpy())
    np.testing.assert_array_equal(got.on_front.to_numpy(dtype=bool), want)
    assert f"Pareto front: {want.sum()} of 24 combinations" in text
    if suffix == ".csv":
        header = data.read_text().splitlines()[0]
        assert "body_acc_rms [m/s^2]" in header and "k1 [N/m]" in header
        assert data.read_text().splitlines()[1].endswith(("true", "false"))


@pytest.mark.slow
def test_pareto_data_refused_before_work_without_force(small_grid: Path, tmp_path: Path) -> None:
    data, fig = tmp_path / "d.csv", tmp_path / "p.png"
    data.write_text("mine\n")
    result = runner.invoke(app, ["plot", "pareto", str(small_grid), "--out", str(fig), "--data", str(data)])
    assert result.exit_code == 2 and "exists" in result.output
    assert data.read_text() == "mine\n" and not fig.exists()  # nothing done
    result = runner.invoke(
        app, ["plot", "pareto", str(small_grid), "--out", str(fig), "--data", str(tmp_path / "d.txt")]
    )
    assert result.exit_code == 2 and ".csv or .parquet" in result.output
    invoke(["plot", "pareto", str(small_grid), "--out", str(fig), "--data", str(data), "--force"])
    assert data.read_text().startswith("mu [kg],k1 [N/m]")


def test_pareto_front_mask_matches_brute_force_with_ties_and_nan() -> None:
    rng = np.random.default_rng(7)
    for _ in range(200):
        n = int(rng.integers(0, 30))
        x, y = rng.integers(0, 5, n).astype(float), rng.integers(0, 5, n).astype(float)
        if n:
            x[rng.integers(0, n)] = np.nan
        want = brute_front(x, y)  # NaN compares false: never dominates, never kept below
        want &= ~(np.isnan(x) | np.isnan(y))
        np.testing.assert_array_equal(analysis.pareto_mask(x, y), want)


# --- plot carpet --------------------------------------------------------------------------------


@pytest.mark.slow
def test_carpet_of_a_frequency_file(freq_file: Path, tmp_path: Path, captured: list) -> None:
    data = tmp_path / "c.parquet"
    text = invoke(["plot", "carpet", str(freq_file), "--out", str(tmp_path / "c.png"), "--data", str(data)])
    df = pd.read_parquet(freq_file)
    fig = captured[0]
    k1_lines, b1_lines = by_gid(fig, "carpet:k1"), by_gid(fig, "carpet:b1")
    assert len(k1_lines) == 4 and len(b1_lines) == 5
    held = df[df.mu == 40.0].sort_values(["k1", "b1"])
    for line, k1 in zip(k1_lines, sorted(df.k1.unique()), strict=True):
        np.testing.assert_array_equal(line.get_xdata(), held[held.k1 == k1].body_acc_wk_rms)
        np.testing.assert_array_equal(line.get_ydata(), held[held.k1 == k1].tire_load_ratio_rms)
    ax = fig.axes[0]
    assert ax.get_xlabel() == "weighted body acceleration a_w [m/s^2]"
    assert ax.get_ylabel() == "RMS dynamic tire load / static load [-]"
    assert "mu = 40 kg" in ax.get_title() and not has_red(fig)  # no lifts_off column: nothing in red
    got = pd.read_parquet(data)
    np.testing.assert_array_equal(got[["mu", "k1", "b1"]].to_numpy(), held[["mu", "k1", "b1"]].to_numpy())
    np.testing.assert_array_equal(got.body_acc_wk_rms, held.body_acc_wk_rms)
    want = brute_front(held.body_acc_wk_rms.to_numpy(), held.tire_load_ratio_rms.to_numpy())
    np.testing.assert_array_equal(got.on_front.to_numpy(), want)  # the slice's own front
    assert f"Pareto front of the slice: {want.sum()} of 20 points" in text
    (front,) = by_gid(fig, "pareto-front")
    assert len(front.get_xdata()) == want.sum()


@pytest.mark.slow
def test_carpet_at_snaps_to_a_level(freq_file: Path, tmp_path: Path) -> None:
    data = tmp_path / "c.csv"
    text = invoke(["plot", "carpet", str(freq_file), "--at", "mu=36", "--out", str(tmp_path / "c.png"),
                   "--data", str(data)])  # fmt: skip
    assert "nearest grid level used: mu=36 -> 35" in text
    got = strip_units(pd.read_csv(data))
    assert len(got) == 20 and (got.mu == 35.0).all()


def test_carpet_thins_lines_on_fine_grids_keeping_both_ends() -> None:
    a, b = np.linspace(1.0, 2.0, 40), np.linspace(10.0, 20.0, 3)
    x = a[:, None] + 0.01 * b[None, :]
    y = 1.0 / x
    fig = plots.carpet(x, y, a, b, ("body_acc_rms", "tire_defl_rms", "k1", "b1"), "t")
    lines = by_gid(fig, "carpet:k1")
    assert len(lines) == plots.CARPET_MAX_LINES and len(by_gid(fig, "carpet:b1")) == 3
    np.testing.assert_array_equal(lines[0].get_xdata(), x[0])
    np.testing.assert_array_equal(lines[-1].get_xdata(), x[-1])
    assert any(f"{plots.CARPET_MAX_LINES} of 40 levels" in t.get_text() for t in fig.legends[0].get_texts())
    plt.close(fig)


def test_carpet_refusals(small_grid: Path, freq_file: Path, tmp_path: Path) -> None:
    result = runner.invoke(app, ["plot", "carpet", str(small_grid), "--out", str(tmp_path / "c.png")])
    assert result.exit_code == 2 and "--metrics iso2631" in result.output
    result = runner.invoke(
        app, ["plot", "carpet", str(freq_file), "--lines", "k1,k2", "--out", str(tmp_path / "c.png")]
    )
    assert result.exit_code == 2 and "'k2' was not swept" in result.output
    result = runner.invoke(app, ["plot", "carpet", str(freq_file), "--at", "k1=2e4", "--out", str(tmp_path / "c.png")])
    assert result.exit_code == 2 and "already a family of carpet lines" in result.output
    assert not (tmp_path / "c.png").exists()


# --- frequency-only columns in plot surface, plot effects and sensitivity -----------------------


@pytest.fixture(scope="module")
def freq_frame(freq_file: Path) -> pd.DataFrame:
    """The frequency file's rows with the modes recomputed from numpy.linalg.eigvals."""
    df = pd.read_parquet(freq_file)
    modes = [eig_modes(r.ms, r.mu, r.k1, r.k2, r.b1, r.b2) for r in df.itertuples()]
    df["body_eig"], df["wheel_eig"] = np.array(modes).T
    return df


def test_frequency_modes_equal_eigvals(freq_frame: pd.DataFrame) -> None:
    np.testing.assert_allclose(freq_frame.body_freq, freq_frame.body_eig, rtol=1e-9)
    np.testing.assert_allclose(freq_frame.wheel_freq, freq_frame.wheel_eig, rtol=1e-9)


@pytest.mark.slow
def test_surface_of_body_freq_equals_eigvals(
    freq_file: Path, freq_frame: pd.DataFrame, tmp_path: Path, captured: list
) -> None:
    invoke(["plot", "surface", str(freq_file), "--z", "body_freq", "--at", "mu=35", "--out", str(tmp_path / "s.png")])
    (mesh,) = [c for c in captured[0].axes[0].collections if type(c).__name__ == "QuadMesh"]
    held = freq_frame[freq_frame.mu == 35.0]
    want = held.pivot(index="b1", columns="k1", values="body_eig").to_numpy()  # rows follow b1, columns k1
    kx, ky = plots.subcells(want.shape[1]), plots.subcells(want.shape[0])  # the map's values at the grid points
    nodes = np.asarray(mesh.get_array()).reshape((want.shape[0] - 1) * ky + 1, -1)[::ky, ::kx]
    np.testing.assert_allclose(nodes, want, rtol=1e-9)


@pytest.mark.slow
def test_effects_of_frequency_columns(
    freq_file: Path, freq_frame: pd.DataFrame, tmp_path: Path, captured: list
) -> None:
    invoke(["plot", "effects", str(freq_file), "--metrics", "wheel_freq,lift_off_fraction",
            "--out", str(tmp_path / "e.png")])  # fmt: skip
    wheel_ax, lift_ax = captured[0].axes[:2]
    gaussian = 0.5 * erfc(1.0 / (math.sqrt(2.0) * freq_frame.tire_load_ratio_rms))  # independent of the column
    for ax, values in ((wheel_ax, freq_frame.wheel_eig), (lift_ax, gaussian)):
        curves = [line for line in ax.lines if len(line.get_xdata()) > 1]
        for line, p in zip(curves, ("mu", "k1", "b1"), strict=True):
            want = values.groupby(freq_frame[p]).mean().to_numpy()
            np.testing.assert_allclose(line.get_ydata(), want, rtol=1e-9, err_msg=p)
    # without --metrics a frequency file gets its own default panels (the grid defaults are not in it)
    invoke(["plot", "effects", str(freq_file), "--out", str(tmp_path / "e2.png")])
    ylabels = [ax.get_ylabel() for ax in captured[1].axes if ax.get_visible()]
    assert len(ylabels) == len(analysis.FREQUENCY_EFFECT_METRICS)
    assert ylabels[0] == "body mode frequency [Hz]"


def test_sensitivity_of_frequency_columns(freq_file: Path, freq_frame: pd.DataFrame) -> None:
    text = invoke(["sensitivity", str(freq_file), "--metrics", "body_freq,wheel_freq", "--format", "json"])
    rows = {(r["metric"], r["parameter"]): r for r in json.loads(text)}
    assert len(rows) == 6
    for metric, column in (("body_freq", "body_eig"), ("wheel_freq", "wheel_eig")):
        values = freq_frame[column]
        for p in ("mu", "k1", "b1"):
            means = values.groupby(freq_frame[p]).mean()
            row = rows[(metric, p)]
            assert row["first_order"] == pytest.approx(means.var(ddof=0) / values.var(ddof=0), rel=1e-9)
            assert row["main_effect_low"] == pytest.approx(means.iloc[0], rel=1e-9)
            assert row["main_effect_high"] == pytest.approx(means.iloc[-1], rel=1e-9)
    # k1 sets the body mode, mu the wheel mode
    assert rows[("body_freq", "k1")]["first_order"] > 0.9 and rows[("wheel_freq", "mu")]["first_order"] > 0.9


# --- out of core: the front, the density bins and the carpet's slice, streamed ------------------


def big_axes(n_k1: int, n_b1: int) -> dict[str, list[float]]:
    """Four swept axes (mu 5, k1, b1, step height 7: odd counts, one middle level), ms and k2 held."""
    return {
        "ms": [255.0],
        "mu": [35.0, 37.5, 40.0, 42.5, 45.0],
        "k1": list(np.linspace(16000.0, 24000.0, n_k1)),
        "k2": [170000.0],
        "b1": list(np.linspace(1000.0, 1800.0, n_b1)),
        "step_height": [0.02, 0.04, 0.06, 0.08, 0.1, 0.12, 0.14],
    }


def tied_table(seed: int = 0):
    """A 420-row grid whose metrics are small integers (many ties and duplicate points) with NaN."""
    from test_out_of_core import synthetic_metrics, synthetic_table

    axes = big_axes(3, 4)
    metrics = synthetic_metrics((5, 3, 4, 7), seed)
    rng = np.random.default_rng(seed)
    metrics["body_acc_rms"] = rng.integers(0, 9, 420).astype(float)
    metrics["tire_defl_rms"] = rng.integers(0, 9, 420).astype(float)
    metrics["body_acc_rms"][rng.integers(0, 420, 5)] = np.nan
    metrics["tire_defl_rms"][rng.integers(0, 420, 5)] = np.nan
    return synthetic_table(axes, metrics)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_streamed_front_equals_the_front_of_the_whole_array(tmp_path: Path, seed: int) -> None:
    from test_out_of_core import write_dataset, write_file

    table = tied_table(seed)
    df = table.to_pandas()
    x, y = df.body_acc_rms.to_numpy(), df.tire_defl_rms.to_numpy()
    want = np.flatnonzero(brute_front(x, y) & ~(np.isnan(x) | np.isnan(y)))  # NaN never on the front
    np.testing.assert_array_equal(want, np.flatnonzero(analysis.pareto_mask(x, y)))
    assert len(want) > 1 and len(np.unique(x[want])) < len(want)  # ties on the front: the test can fail on them
    sources = [
        write_file(tmp_path / "g.parquet", table, row_group=50),
        write_dataset(tmp_path / "ds", table, 77),
    ]
    for path in sources:
        for rows in (1, 5, 64, 131, 1000):
            got = analysis.stream_front(path, "body_acc_rms", "tire_defl_rms", density=False, batch_rows=rows)
            np.testing.assert_array_equal(got.rows, want, err_msg=f"{path.name} batch {rows}")
            front = got.points
            np.testing.assert_array_equal(front.x, x[want])
            np.testing.assert_array_equal(front.y, y[want])
            np.testing.assert_array_equal(front.lifts_off, df.lifts_off.to_numpy()[want])
            for p in ("mu", "k1", "b1", "step_height"):
                np.testing.assert_array_equal(front.params[p], df[p].to_numpy()[want])
            assert got.n_rows == 420 and got.lifts_off == int(df.lifts_off.sum())
    pd.testing.assert_frame_equal(  # pareto_front (two streamed passes) as the whole-array front, sorted by x
        analysis.pareto_front(sources[1]).to_pandas(),
        df.iloc[want]
        .sort_values("body_acc_rms", kind="stable")[analysis.pareto_front(sources[0]).column_names]
        .reset_index(drop=True),
    )


def test_density_bins_equal_hexbin_and_histogram2d_of_the_whole_array() -> None:
    rng = np.random.default_rng(5)
    n = 50_000
    x, y = rng.random(n) ** 2, rng.normal(size=n)
    x[:10] = np.nan
    y[10:13] = np.inf
    lifts = rng.random(n) < x
    ok = np.isfinite(x) & np.isfinite(y)
    bins = analysis.DensityBins((x[ok].min(), x[ok].max()), (y[ok].min(), y[ok].max()), 47, lifts=True)
    for start in range(0, n, 999):  # batch by batch
        bins.add(x[start : start + 999], y[start : start + 999], lifts[start : start + 999])
    fig, ax = plt.subplots()
    ref = ax.hexbin(x[ok], y[ok], gridsize=47, mincnt=1)  # matplotlib on the whole array
    cx, cy, counts = bins.hexagons()
    np.testing.assert_allclose(np.column_stack([cx, cy]), ref.get_offsets(), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(counts, ref.get_array())
    plt.close(fig)
    edges = (np.linspace(x[ok].min(), x[ok].max(), 48), np.linspace(y[ok].min(), y[ok].max(), 48))
    np.testing.assert_array_equal(bins.total, np.histogram2d(x[ok], y[ok], bins=edges)[0])
    np.testing.assert_array_equal(bins.lifted, np.histogram2d(x[ok & lifts], y[ok & lifts], bins=edges)[0])
    assert (bins.seen, bins.rows, bins.lifted_rows) == (n, ok.sum(), (ok & lifts).sum())


def test_finite_ranges_from_statistics_or_a_streamed_pass(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from test_out_of_core import write_file

    table = tied_table()
    df = table.to_pandas()
    path = write_file(tmp_path / "g.parquet", table, row_group=50)
    names = ["body_acc_rms", "tire_defl_rms", "settling_time"]
    want = {m: (np.nanmin(df[m]), np.nanmax(df[m])) for m in names}
    assert pareto._statistics_range(path, "body_acc_rms") == want["body_acc_rms"]  # from the footers
    assert analysis.finite_ranges(path, names) == want
    monkeypatch.setattr(pareto, "_statistics_range", lambda path, name: None)  # no statistics: one pass
    assert analysis.finite_ranges(path, names, batch_rows=7) == want
    no_stats = tmp_path / "n.parquet"
    pq.write_table(table, no_stats, write_statistics=False)
    monkeypatch.undo()
    assert pareto._statistics_range(no_stats, "body_acc_rms") is None
    assert analysis.finite_ranges(no_stats, names) == want


@pytest.mark.slow
def test_stream_front_memory_is_the_front_and_a_batch_not_a_column(tmp_path: Path) -> None:
    """numpy's peak (tracemalloc) while 400 000 rows stream by in batches of 4096: below one
    column (3.2 MB) and within the bound stated in stream_front's docstring."""
    import tracemalloc

    from test_out_of_core import synthetic_table, write_file

    axes = {"mu": list(np.linspace(35, 45, 20)), "k1": list(np.linspace(16e3, 24e3, 50)), "b1": list(range(400))}
    n = 400_000
    rng = np.random.default_rng(2)
    u = rng.random(n)
    metrics = {"body_acc_rms": u, "tire_defl_rms": 1.0 / (0.01 + u) + rng.random(n), "tire_load_ratio_peak": 2 * u}
    path = write_file(tmp_path / "big.parquet", synthetic_table(axes, metrics), row_group=1 << 14)
    batch = 1 << 12
    tracemalloc.start()
    try:
        got = analysis.stream_front(path, "body_acc_rms", "tire_defl_rms", batch_rows=batch)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    k, d = len(got.rows), 3
    assert got.density.rows == n and 0 < got.lifts_off < n
    assert peak < 8 * n  # less than one column
    assert peak < analysis.FRONT_BYTES_PER_BATCH_ROW * batch + 8 * (d + 4) * k + 100_000  # the stated bound
    np.testing.assert_array_equal(got.rows, np.flatnonzero(analysis.pareto_mask(u, metrics["tire_defl_rms"])))


@pytest.fixture(scope="module")
def big_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 35 000-row dataset (above plots.SCATTER_MAX_POINTS: the streamed view), three partitions."""
    from test_out_of_core import synthetic_metrics, synthetic_table, write_dataset

    table = synthetic_table(big_axes(20, 50), synthetic_metrics((5, 20, 50, 7), 4))
    return write_dataset(tmp_path_factory.mktemp("big") / "ds", table, 9000)


@pytest.mark.slow
def test_plot_pareto_streams_a_large_dataset(
    big_dataset: Path, tmp_path: Path, captured: list, monkeypatch: pytest.MonkeyPatch
) -> None:
    from qcar_fast import store

    df = pd.concat([pd.read_parquet(p) for p in sorted(big_dataset.glob("part-*.parquet"))], ignore_index=True)
    assert len(df) == 35_000 > plots.SCATTER_MAX_POINTS
    monkeypatch.setattr(store, "read_column", lambda *a: pytest.fail("a whole column was read"))
    data = tmp_path / "d.parquet"
    text = invoke(["plot", "pareto", str(big_dataset), "--at", "step_height=0.075", "--out", str(tmp_path / "p.png"),
                   "--data", str(data)])  # fmt: skip
    # step_height is an operating condition: the front is that of the rows at 0.08 m (one level of 7)
    level = (df.step_height == 0.08).to_numpy()
    x, y = df.body_acc_rms.to_numpy(), df.tire_defl_rms.to_numpy()
    front = np.zeros(len(df), dtype=bool)
    front[level] = brute_front_chunked(x[level], y[level])
    assert level.sum() == 5000 and f"Pareto front: {front.sum()} of 5,000 combinations" in text
    assert "nearest grid level used: step_height=0.075 -> 0.08" in text
    # --data: the front's rows and the carpet's (mu at its centre 40, step height 0.08), once each, grid order
    held = (df.mu == 40.0) & (df.step_height == 0.08)
    want = df[front | held][["mu", "k1", "b1", "step_height", "body_acc_rms", "tire_defl_rms", "lifts_off"]]
    got = pd.read_parquet(data)
    assert len(got) == len(want) < 2000
    for c in want.columns:
        np.testing.assert_array_equal(got[c].to_numpy(), want[c].to_numpy(), err_msg=c)
    np.testing.assert_array_equal(got.on_front.to_numpy(), front[front | held])
    # the figure: every point of that level in the density, the front, the carpet through the slice
    fig = captured[0]
    (density,) = by_gid(fig, "density")
    assert density.get_array().sum() == level.sum() and "combinations per hexagon" in fig.axes[1].get_ylabel()
    assert "5,000 of 35,000 combinations" in fig.axes[0].get_title()
    (line,) = by_gid(fig, "pareto-front")
    order = np.argsort(x[front], kind="stable")
    np.testing.assert_array_equal(line.get_xdata(), x[front][order])
    k1_lines = by_gid(fig, "carpet:k1")
    assert len(k1_lines) == plots.CARPET_MAX_LINES
    first = df[held & (df.k1 == df.k1.min())].sort_values("b1")
    np.testing.assert_array_equal(k1_lines[0].get_xdata(), first.body_acc_rms)
    lifts = df.lifts_off.to_numpy()
    assert 0 < lifts[level].sum() < level.sum() and has_red(fig)  # some lift off: the red region
    # the same density as the whole-array call draws from that level's rows, on the file's range
    ranges = analysis.finite_ranges(big_dataset, ["body_acc_rms", "tire_defl_rms"])
    whole = analysis.DensityBins(ranges["body_acc_rms"], ranges["tire_defl_rms"], plots.HEXBIN_GRIDSIZE, True)
    whole.add(x[level], y[level], lifts[level])
    ref_fig = plots.pareto(x[front], y[front], np.ones(front.sum(), bool), lifts[front], "body_acc_rms",
                           "tire_defl_rms", density=whole)  # fmt: skip
    (ref,) = by_gid(ref_fig, "density")
    np.testing.assert_array_equal(ref.get_array(), density.get_array())
    np.testing.assert_allclose(ref.get_offsets(), density.get_offsets(), rtol=0, atol=1e-12)
    plt.close(ref_fig)


@pytest.mark.slow
def test_plot_carpet_reads_only_the_slice(big_dataset: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    from qcar_fast import store

    monkeypatch.setattr(store, "read_column", lambda *a: pytest.fail("a whole column was read"))
    data = tmp_path / "c.csv"
    text = invoke(["plot", "carpet", str(big_dataset), "--x", "body_acc_rms", "--y", "tire_defl_rms", "--at",
                   "mu=45", "--out", str(tmp_path / "c.png"), "--data", str(data)])  # fmt: skip
    df = pd.concat([pd.read_parquet(p) for p in sorted(big_dataset.glob("part-*.parquet"))], ignore_index=True)
    held = df[(df.mu == 45.0) & (df.step_height == 0.08)]  # step height at its middle level (of 7)
    got = strip_units(pd.read_csv(data))
    np.testing.assert_array_equal(got[["k1", "b1"]].to_numpy(), held[["k1", "b1"]].to_numpy())
    want = brute_front(held.body_acc_rms.to_numpy(), held.tire_defl_rms.to_numpy())
    np.testing.assert_array_equal(got.on_front.to_numpy(), want)
    assert f"Pareto front of the slice: {want.sum()} of 1,000 points" in text


# --- fronts per operating level, tire words, road in the title, labels clear of lines ---


@pytest.fixture(scope="module")
def sine_grid(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A sine road at 2 frequencies (an operating condition) over k1 x b1 (3 x 4) at mu = 40 kg."""
    path = tmp_path_factory.mktemp("op") / "sine.parquet"
    spec = GridSpec.from_strings({"sine_freq": "1,4", "k1": "16000:24000:3", "b1": "1000:1800:4", "mu": "40"}, 3,
                                 Physics(road="sine"))  # fmt: skip
    write_grid(spec, path, SolverConfig(t_end=1.0))
    return path


@pytest.mark.slow
def test_pareto_one_front_per_operating_level(sine_grid: Path, tmp_path: Path, captured: list) -> None:
    """A front across sine frequencies would be the mildest excitation's points only: each
    frequency gets its own front, equal to the brute-force front of its rows."""
    data = tmp_path / "p.csv"
    out = invoke(["plot", "pareto", str(sine_grid), "--out", str(tmp_path / "p.png"), "--data", str(data)])
    assert "of 24 combinations, one front per level of sine_freq" in out
    (fig,) = captured
    frame = pq.read_table(sine_grid).to_pandas()
    fronts = by_gid(fig, "pareto-front")
    assert len(fronts) == 2
    names = [t.get_text() for t in fig.legends[0].get_texts()]
    for f, line in zip((1.0, 4.0), fronts, strict=True):
        assert f"Pareto front at sine_freq = {f:g} Hz" in line.get_label() and line.get_label() in names
        rows = frame[frame["sine_freq"] == f]
        keep = brute_front(rows["body_acc_rms"].to_numpy(), rows["tire_defl_rms"].to_numpy())
        want = sorted(zip(rows["body_acc_rms"][keep], rows["tire_defl_rms"][keep], strict=True))
        got = sorted(zip(line.get_xdata(), line.get_ydata(), strict=True))
        np.testing.assert_allclose(got, want, rtol=0, atol=0)
        assert line.get_linestyle() == "None"  # markers, not a saw-tooth line through them
    written = strip_units(pd.read_csv(data))
    assert int(written["on_front"].sum()) == sum(len(line.get_xdata()) for line in fronts)


@pytest.mark.slow
def test_pareto_at_an_operating_level_draws_that_levels_front(sine_grid: Path, tmp_path: Path, captured: list) -> None:
    out = invoke(["plot", "pareto", str(sine_grid), "--at", "sine_freq=3.5", "--out", str(tmp_path / "p.png")])
    assert "sine_freq=3.5 -> 4" in out and " of 12 combinations" in out
    (fig,) = captured
    (front,) = by_gid(fig, "pareto-front")
    rows = pq.read_table(sine_grid).to_pandas().query("sine_freq == 4")
    keep = brute_front(rows["body_acc_rms"].to_numpy(), rows["tire_defl_rms"].to_numpy())
    assert len(front.get_xdata()) == keep.sum()
    assert "12 of 24 combinations" in fig.axes[0].get_title()


@pytest.mark.slow
def test_pareto_refuses_too_many_operating_levels_and_a_streamed_file_without_at(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = tmp_path / "s.parquet"
    spec = GridSpec.from_strings({"sine_freq": "1:7:7", "k1": "16000,24000", "b1": "1400", "mu": "40"}, 3,
                                 Physics(road="sine"))  # fmt: skip
    write_grid(spec, path, SolverConfig(t_end=0.5))
    out = tmp_path / "p.png"
    result = runner.invoke(app, ["plot", "pareto", str(path), "--out", str(out)])
    lines = [line for line in result.output.splitlines() if line.strip()]
    assert result.exit_code == 2 and len(lines) == 1, result.output
    assert "sine_freq" in lines[0] and "design parameters" in lines[0] and "--at sine_freq=1" in lines[0]
    assert not out.exists()
    assert runner.invoke(app, ["plot", "pareto", str(path), "--at", "sine_freq=2", "--out", str(out)]).exit_code == 0
    monkeypatch.setattr(plots, "SCATTER_MAX_POINTS", 5)  # 14 rows: the streamed path
    result = runner.invoke(app, ["plot", "pareto", str(path), "--out", str(out), "--force"])
    assert result.exit_code == 2 and "give each a level with --at, e.g. --at sine_freq=1" in result.output
    result = runner.invoke(app, ["plot", "pareto", str(path), "--out", str(out), "--force", "--at", "sine_freq=2"])
    assert result.exit_code == 0 and "of 2 combinations" in result.output  # streamed, one level's rows only


@pytest.mark.slow
def test_lift_off_words_follow_the_tire_law(tmp_path: Path, captured: list) -> None:
    path = tmp_path / "c.parquet"
    spec = GridSpec.from_strings({"k1": "16000:24000:3", "b1": "1000:1800:3", "mu": "40"}, 3, Physics(tire="contact"))
    write_grid(spec, path, SolverConfig(t_end=1.0))
    invoke(["plot", "pareto", str(path), "--out", str(tmp_path / "p.png")])
    title = captured[0].axes[0].get_title()
    assert "every one of the 9 combinations lifts the wheel off (contact tire" in title
    assert "linear" not in title


@pytest.mark.slow
def test_carpet_title_names_the_road_and_the_speed(freq_file: Path, tmp_path: Path, captured: list) -> None:
    invoke(["plot", "carpet", str(freq_file), "--out", str(tmp_path / "c.png")])
    assert "ISO 8608 class C road, speed = 20 m/s" in captured[0].axes[0].get_title()


def _densified(ax: plt.Axes, skip: object = None) -> np.ndarray:
    """Every drawn line of ``ax`` in pixels, a point every pixel (an independent sampling)."""
    pts = []
    for line in ax.lines:
        xy = ax.transData.transform(np.column_stack([line.get_xdata(), line.get_ydata()]).astype(float))
        xy = xy[np.all(np.isfinite(xy), axis=1)]
        if line.get_linestyle() in ("None", "") or len(xy) < 2:
            pts.append(xy)
            continue
        for a, b in zip(xy[:-1], xy[1:], strict=True):
            k = max(int(np.hypot(*(b - a))), 1)
            pts.append(a + (b - a) * np.linspace(0, 1, k + 1)[:, None])
    return np.concatenate(pts)


@pytest.mark.slow
@pytest.mark.parametrize("n", [4, 20])
def test_carpet_labels_inside_apart_and_off_the_lines(tmp_path: Path, captured: list, n: int) -> None:
    """Carpet labels (k1 = ..., b1 = ...): inside the frame, clear of each other and of every
    line and point (the k1 labels sat on the b1 = 1000 line; 1703 and 1800 overlapped)."""
    path = tmp_path / "f.parquet"
    spec = GridSpec.from_strings({"k1": f"16000:24000:{n}", "b1": f"1000:1800:{n}", "mu": "40", "speed": "20"}, 3,
                                 Physics(road="iso8608", road_class="C"))  # fmt: skip
    frequency.write_frequency(spec, path, command="test")
    invoke(["plot", "carpet", str(path), "--out", str(tmp_path / "c.png")])
    (fig,) = captured
    ax = fig.axes[0]
    fig.canvas.draw()
    r = fig.canvas.get_renderer()
    frame = ax.get_window_extent(r)
    labels = [t for t in ax.texts if str(t.get_gid()).startswith("carpet-label") and t.get_visible()]
    drawn = 2 * min(n, plots.CARPET_MAX_LINES)
    assert len(labels) >= 0.75 * drawn  # a crowded carpet drops a few middle labels, not more
    texts = {t.get_text() for t in labels}
    assert {"k1 = 16000", "24000", "b1 = 1000", "1800"} <= texts  # each family's ends always shown
    boxes = [t.get_window_extent(r) for t in labels]
    pts = _densified(ax)
    for t, box in zip(labels, boxes, strict=True):
        assert frame.x0 <= box.x0 and box.x1 <= frame.x1 and frame.y0 <= box.y0 and box.y1 <= frame.y1, t.get_text()
        inner = box.padded(-1.0)
        inside = (pts[:, 0] > inner.x0) & (pts[:, 0] < inner.x1) & (pts[:, 1] > inner.y0) & (pts[:, 1] < inner.y1)
        assert not inside.any(), t.get_text()
    assert not any(a.overlaps(b) for i, a in enumerate(boxes) for b in boxes[i + 1 :])


@pytest.mark.slow
def test_pareto_axes_say_lower_is_better_in_words(small_grid: Path, tmp_path: Path, captured: list) -> None:
    invoke(["plot", "pareto", str(small_grid), "--out", str(tmp_path / "p.png")])
    ax = captured[0].axes[0]
    assert ax.get_ylabel().endswith("(lower: better road holding)") and "<-" not in ax.get_ylabel()
    assert ax.get_xlabel().endswith("(lower: better comfort)")
