"""The explorer page (no browser): self-contained, within its size budget, holding exactly the
file's values at the levels it says it kept; bad input is one line and exit code 2."""

from __future__ import annotations

import base64
import json
import math
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from qcar_fast import explore, store
from qcar_fast.cli import app
from qcar_fast.dataset import write_dataset
from qcar_fast.engine import SolverConfig
from qcar_fast.grid import GridSpec
from qcar_fast.metrics import BASIC
from qcar_fast.sweep import write_grid

runner = CliRunner()
AXES = {"mu": "35:45:3", "k1": "16000:24000:4", "b1": "1000:1800:5", "step_height": "0.02:0.06:3"}


@pytest.fixture(scope="module")
def grid_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("e") / "g.parquet"
    write_grid(GridSpec.from_strings(AXES, 3), path, SolverConfig(t_end=0.5))
    return path


def synthetic(path: Path, axes: dict[str, np.ndarray], tire: str = "linear") -> Path:
    """A grid file of the given swept axes with random metric values (no simulation), written in
    row groups as ``grid`` writes them: for size checks on 10^6 rows in a second."""
    order = list(axes)
    run = {"axes": {n: [float(v) for v in axes[n]] for n in order}, "axis_order": order, "laws": {"tire": tire}}
    sch = store.schema(order, run, BASIC)
    shape = [len(axes[n]) for n in order]
    rows = math.prod(shape)
    rng = np.random.default_rng(7)
    with pq.ParquetWriter(path, sch) as writer:
        for start in range(0, rows, 1 << 17):
            index = np.arange(start, min(rows, start + (1 << 17)))
            cols = {n: axes[n][i] for n, i in zip(order, np.unravel_index(index, shape), strict=True)}
            for m in BASIC:
                cols[m] = rng.random(len(index)) > 0.5 if m == "lifts_off" else rng.uniform(0, 3, len(index))
            writer.write_table(store.table(cols, sch))
    return path


def embedded(page: str) -> dict:
    """The page's data: the JSON in its qcar-data script element."""
    match = re.search(r"<script type='application/json' id='qcar-data'>(.*?)</script>", page, re.S)
    assert match is not None
    return json.loads(match.group(1).replace("<\\/", "</"))


def decode(b64: str) -> np.ndarray:
    return np.frombuffer(base64.b64decode(b64), dtype="<f4")


def file_cube(path: Path, metric: str, swept: list[str]) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """Levels and grid-shaped values of a metric, straight from pyarrow (no qcar_fast reader):
    each row placed by looking its parameter values up among the sorted levels."""
    t = (
        pq.read_table(path, columns=[*swept, metric])
        if path.is_file()
        else pa.concat_tables(pq.read_table(p, columns=[*swept, metric]) for p in sorted(path.glob("part-*.parquet")))
    )
    levels = {p: np.unique(t[p].to_numpy()) for p in swept}
    out = np.full([len(levels[p]) for p in swept], np.nan)
    index = tuple(np.searchsorted(levels[p], t[p].to_numpy()) for p in swept)
    out[index] = t[metric].to_numpy()
    return levels, out


def test_kept_levels_keep_ends_and_spread_evenly() -> None:
    np.testing.assert_array_equal(explore.kept_levels(5, 25), np.arange(5))
    np.testing.assert_array_equal(explore.kept_levels(97, 25), np.arange(0, 97, 4))  # every 4th: 96 = 24 * 4
    kept = explore.kept_levels(100, 25)
    assert len(kept) == 25 and kept[0] == 0 and kept[-1] == 99
    assert set(np.diff(kept)) <= {4, 5}  # 99 / 24 = 4.125 apart, rounded


def test_fit_counts_shrink_the_largest_axis_first() -> None:
    assert explore.fit_counts([100, 100, 100], 25, 11, 10**6) == [25, 25, 25]
    counts = explore.fit_counts([10] * 6, 25, 12, 900_000)  # 10^6 cells would not fit
    assert math.prod(counts) * 12 <= 900_000 < math.prod(counts) * 12 * 7 / 6
    assert max(counts) - min(counts) <= 1


def test_page_is_self_contained(grid_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "e.html"
    result = runner.invoke(app, ["explore", str(grid_file), "-o", str(out)])
    assert result.exit_code == 0, result.output
    assert f"wrote {out}" in result.output
    page = out.read_text()
    assert "plotly.js v" in page and "Plotly.react" in page  # plotly.js itself is inside
    assert not re.search(r"<script[^>]*\ssrc\s*=", page, re.I)  # no script loaded from anywhere
    assert not re.search(r"<link[^>]*href\s*=\s*['\"]?https?://", page, re.I)  # no stylesheet or font
    assert not re.search(r"url\(\s*['\"]?https?://", page[page.index("<style>") : page.index("</style>")])


@pytest.mark.parametrize("spelling", ["cdn", "CDN"])
def test_plotly_cdn_page_is_small_and_links_plotly(grid_file: Path, tmp_path: Path, spelling: str) -> None:
    """--plotly cdn: the same page without plotly.js inside (a 27-row grid: a few kB, not 4.8 MB),
    loading the plotly.js version plotly.py bundles from plotly's CDN."""
    from plotly.offline import get_plotlyjs_version

    out = tmp_path / "c.html"
    result = runner.invoke(app, ["explore", str(grid_file), "-o", str(out), "--plotly", spelling])
    assert result.exit_code == 0, result.output
    page = out.read_text()
    assert out.stat().st_size < 100_000, out.stat().st_size
    assert "kB;" in result.output  # the size said in kB, not '0.0 MB'
    srcs = re.findall(r"<script[^>]*\ssrc\s*=\s*'([^']+)'", page)
    assert srcs == [f"https://cdn.plot.ly/plotly-{get_plotlyjs_version()}.min.js"]
    assert "plotly.js v" not in page and "Plotly.react" in page  # only our script is inline
    assert "loaded over the network" in page
    inline = tmp_path / "i.html"
    assert runner.invoke(app, ["explore", str(grid_file), "-o", str(inline)]).exit_code == 0
    assert inline.stat().st_size > 40 * out.stat().st_size  # the default stays self-contained


def test_plotly_mode_refused_with_one_line(grid_file: Path, tmp_path: Path) -> None:
    result = runner.invoke(app, ["explore", str(grid_file), "-o", str(tmp_path / "x.html"), "--plotly", "web"])
    assert result.exit_code == 2
    assert "inline" in result.output and "cdn" in result.output
    assert not (tmp_path / "x.html").exists()


def test_embedded_values_are_the_files_at_the_kept_levels(grid_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "e.html"
    explore.write_explorer(grid_file, out, max_points=3)
    page = out.read_text()
    data = embedded(page)
    swept = [a["name"] for a in data["swept"]]
    assert swept == ["step_height", "mu", "k1", "b1"]  # grid order
    want_kept = {"step_height": [0, 1, 2], "mu": [0, 1, 2], "k1": [0, 1, 3], "b1": [0, 2, 4]}  # middles kept
    assert "<b>k1</b>: 3 of 4 levels" in page and "<b>b1</b>: 3 of 5 levels" in page
    assert "<b>mu</b>: all levels" in page
    assert "Levels kept: step_height: 3 of 3, mu: 3 of 3, k1: 3 of 4, b1: 3 of 5 (evenly spaced in index" in page
    assert data["initial"]["at"] == {"step_height": 1, "mu": 1, "k1": 1, "b1": 1}  # the middle levels: 1 of 0..2
    names = [m["name"] for m in data["metrics"]]
    assert "tire_load_ratio_peak" in names and "lifts_off" not in names  # the flag is no metric
    assert data["boundary"] == {"kind": "ratio", "metric": "tire_load_ratio_peak", "level": 1.0}
    for m in data["metrics"]:
        levels, cube = file_cube(grid_file, m["name"], swept)
        for a in data["swept"]:
            np.testing.assert_array_equal(a["levels"], levels[a["name"]][want_kept[a["name"]]])
            assert a["total"] == len(levels[a["name"]])
        want = cube[np.ix_(*(want_kept[p] for p in swept))].astype(np.float32)
        np.testing.assert_array_equal(decode(m["data"]).reshape(want.shape), want)
        finite = want[np.isfinite(want)]
        if finite.size:
            assert (m["min"], m["max"]) == (float(finite.min()), float(finite.max()))


def test_dataset_folder_gives_the_same_page_data(grid_file: Path, tmp_path: Path) -> None:
    folder = tmp_path / "ds"
    write_dataset(GridSpec.from_strings(AXES, 3), folder, SolverConfig(t_end=0.5), chunk_rows=32, partition_rows=64)
    assert len(list(folder.glob("part-*.parquet"))) == 3  # 180 rows in 3 partitions
    a = explore.sample(grid_file, 3)
    b = explore.sample(folder, 3)
    assert a.rows == b.rows == 180
    for m in a.metrics:
        np.testing.assert_array_equal(a.metrics[m], b.metrics[m])
    levels, cube = file_cube(folder, "body_acc_rms", list(b.swept))
    np.testing.assert_array_equal(b.metrics["body_acc_rms"], cube[np.ix_(*b.kept.values())].astype(np.float32))


@pytest.mark.parametrize("case", ["no ratio", "contact tire"])
def test_flag_boundary_where_the_ratio_is_absent_or_clamped(tmp_path: Path, case: str) -> None:
    axes = {"k1": np.linspace(16000, 24000, 4), "b1": np.linspace(1000, 1800, 3)}
    path = synthetic(tmp_path / "s.parquet", axes, "contact" if case == "contact tire" else "linear")
    t = pq.read_table(path)
    if case == "no ratio":
        pq.write_table(t.drop_columns(["tire_load_ratio_peak"]).replace_schema_metadata(t.schema.metadata), path)
    s = explore.sample(path)
    assert s.boundary == ("flag", None, 0.5)
    np.testing.assert_array_equal(s.flag.ravel(), t["lifts_off"].to_numpy(zero_copy_only=False).astype(np.uint8))
    data = explore.page_data(s)
    np.testing.assert_array_equal(np.frombuffer(base64.b64decode(data["boundary"]["data"]), np.uint8), s.flag.ravel())


@pytest.mark.slow
@pytest.mark.parametrize(
    ("shape", "kept"),
    [((100, 100, 100), (25, 25, 25)), ((10,) * 6, None)],
    ids=["3x100", "6x10"],
)
def test_size_budget_for_a_million_rows(tmp_path: Path, shape: tuple[int, ...], kept: tuple | None) -> None:
    names = ["mu", "k1", "b1", "ms", "k2", "b2"][: len(shape)]
    axes = {n: np.linspace(1.0, 2.0, k) * (i + 1) for i, (n, k) in enumerate(zip(names, shape, strict=True))}
    path = synthetic(tmp_path / "big.parquet", axes)
    out = tmp_path / "big.html"
    summary = explore.write_explorer(path, out)
    size = out.stat().st_size
    assert size == summary.page_bytes <= explore.SIZE_BUDGET
    counts = tuple(summary.kept[n][0] for n in names)
    if kept is not None:
        assert counts == kept
        assert "<b>mu</b>: 25 of 100 levels" in out.read_text()
    else:  # 10^6 cells x every metric do not fit: the axes shrink evenly, as little as needed
        from plotly.offline import get_plotlyjs

        per_cell = len([m for m in BASIC if m != "lifts_off"])  # one value per metric (no flag here)
        cap = explore.value_cap(len(get_plotlyjs().encode()))
        assert max(counts) - min(counts) <= 1 and math.prod(counts) * per_cell <= cap
        assert math.prod(counts) * per_cell * (min(counts) + 1) / min(counts) > cap  # one more level would not fit


@pytest.mark.slow
def test_bad_inputs_exit_2_with_one_line(grid_file: Path, tmp_path: Path) -> None:
    one_axis = synthetic(tmp_path / "one.parquet", {"k1": np.array([1.0, 2.0, 3.0])})
    text = tmp_path / "t.parquet"
    text.write_text("not parquet")
    existing = tmp_path / "there.html"
    existing.write_text("keep me")
    cases = [
        ([str(tmp_path / "missing.parquet"), "-o", str(tmp_path / "a.html")], "no such file"),
        ([str(text), "-o", str(tmp_path / "a.html")], "not a Parquet file"),
        ([str(one_axis), "-o", str(tmp_path / "a.html")], "two swept parameters"),
        ([str(grid_file), "-o", str(tmp_path / "a.png")], ".html"),
        ([str(grid_file), "-o", str(tmp_path / "nofolder" / "a.html")], "does not exist"),
        ([str(grid_file), "-o", str(existing)], "--force"),
        ([str(grid_file), "-o", str(tmp_path / "a.html"), "--max-points", "1"], "max-points"),
        ([str(tmp_path), "-o", str(tmp_path / "a.html")], "not a qcar-fast file or dataset"),
    ]
    for args, words in cases:
        result = runner.invoke(app, ["explore", *args])
        assert result.exit_code == 2, (args, result.output)
        assert words in result.output, (args, result.output)
        assert "Traceback" not in result.output
    assert existing.read_text() == "keep me"  # never overwritten without --force
    assert not (tmp_path / "a.html").exists()
    assert runner.invoke(app, ["explore", str(grid_file), "-o", str(existing), "-f"]).exit_code == 0
    assert existing.read_text().startswith("<!DOCTYPE html>")


def test_other_commands_do_not_import_plotly() -> None:
    code = "import sys, qcar_fast.cli, qcar_fast.explore; print('plotly' in sys.modules)"
    assert subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout == "False\n"
