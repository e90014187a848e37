"""Every command that reads a grid file, on every kind of file that is not one: exit 2, one
line on stderr naming the path, no traceback; through the CLI runner and through ``main``."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from typer.testing import CliRunner

from qcar_fast import store
from qcar_fast.cli import app, main
from qcar_fast.engine import SolverConfig
from qcar_fast.grid import GridSpec
from qcar_fast.model import ParameterError
from qcar_fast.sweep import write_grid

runner = CliRunner()


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("good") / "g.parquet"
    write_grid(
        GridSpec.from_strings({"mu": "40", "k1": "16000:24000:3", "b1": "1000:1800:3"}, 3),
        path,
        SolverConfig(t_end=0.2),
    )
    return path


def _with_metadata(value: bytes) -> Callable[[Path, Path], None]:
    def make(good: Path, path: Path) -> None:
        table = pq.read_table(good)
        pq.write_table(table.replace_schema_metadata({b"qcar_fast": value}), path)

    return make


def _with_run(change: Callable[[dict], dict]) -> Callable[[Path, Path], None]:
    def make(good: Path, path: Path) -> None:
        run = store.read_run(good)
        _with_metadata(json.dumps(change(run)).encode())(good, path)

    return make


def _axes(**axes: object) -> Callable[[dict], dict]:
    return lambda run: {**run, "axes": {**run["axes"], **axes}}


def _pandas(good: Path, path: Path) -> None:
    pd.read_parquet(good).to_parquet(path)  # the same columns, but pandas' metadata, not ours


def _damaged_pages(good: Path, path: Path) -> None:
    data = bytearray(good.read_bytes())
    end = pq.ParquetFile(good).metadata.row_group(0).column(15).data_page_offset
    data[100:end] = b"\x55" * (end - 100)  # column chunks overwritten, the footer intact
    path.write_bytes(bytes(data))


VARIANTS: dict[str, Callable[[Path, Path], None]] = {
    "metadata not JSON": _with_metadata(b"{not json"),
    "metadata not UTF-8": _with_metadata(b"\xff\xfe\xfa"),
    "metadata a JSON list": _with_metadata(b"[1, 2]"),
    "metadata a JSON string": _with_metadata(b'"axes"'),
    "no axes": _with_run(lambda run: {k: v for k, v in run.items() if k != "axes"}),
    "axes a list": _with_run(lambda run: {**run, "axes": [16000, 20000]}),
    "axis missing": _with_run(lambda run: {**run, "axes": {k: v for k, v in run["axes"].items() if k != "k1"}}),
    "axis a string": _with_run(_axes(k1="16000:24000")),
    "axis empty": _with_run(_axes(k1=[])),
    "axis with NaN": _with_run(_axes(k1=[float("nan"), 20000.0, 24000.0])),
    "axis with text": _with_run(_axes(b1=[1000, "1400", 1800])),
    "axis with true": _with_run(_axes(mu=[True])),
    "axes that describe other rows": _with_run(_axes(mu=[35.0, 45.0])),
    "Parquet from pandas": _pandas,
    "Parquet of another table": lambda good, path: pq.write_table(pa.table({"a": [1.0]}), path),
    "text": lambda good, path: path.write_text("hello, not parquet\n"),
    "empty": lambda good, path: path.write_bytes(b""),
    "truncated": lambda good, path: path.write_bytes(good.read_bytes()[: good.stat().st_size // 2]),
    "damaged pages": _damaged_pages,
    "folder": lambda good, path: path.mkdir(),
    "missing": lambda good, path: None,
}

COMMANDS = {
    "query": ["query"],
    "query --where": ["query", "--where", "k1 > 0", "--format", "csv"],
    "query --best": ["query", "--best", "body_acc_rms"],
    "sensitivity": ["sensitivity"],
    "sensitivity --curves": ["sensitivity", "--curves"],
    "plot surface": ["plot", "surface", "--out", "{tmp}/s.png"],
    "plot effects": ["plot", "effects", "--out", "{tmp}/e.png"],
    "plot pareto": ["plot", "pareto", "--out", "{tmp}/p.png"],
    "describe": ["describe"],
}

# Variants a command may accept: query and pareto read rows, and do not check them against the axes.
ROWS_ONLY = {"axes that describe other rows"}


def _args(command: str, path: Path, tmp: Path) -> list[str]:
    words = COMMANDS[command]
    n = 2 if words[0] == "plot" else 1
    return [*words[:n], str(path), *(w.replace("{tmp}", str(tmp)) for w in words[n:])]


def _applies(command: str, variant: str) -> bool:
    if command == "describe" and variant == "damaged pages":
        return False  # describe reads the footer and one column, not the damaged pages
    return not (variant in ROWS_ONLY and command.startswith(("query", "plot pareto", "describe")))


@pytest.mark.parametrize(("command", "variant"), [(c, v) for c in COMMANDS for v in VARIANTS if _applies(c, v)])
def test_every_reader_refuses_every_bad_file(good: Path, tmp_path: Path, command: str, variant: str) -> None:
    path = tmp_path / "bad.parquet"
    VARIANTS[variant](good, path)
    result = runner.invoke(app, _args(command, path, tmp_path))
    lines = result.output.strip().splitlines()
    assert result.exit_code == 2, result.output
    assert len(lines) == 1 and lines[0].startswith("Error: ") and str(path) in lines[0], result.output
    assert not list(tmp_path.glob("*.png"))


@pytest.mark.slow
@pytest.mark.parametrize("variant", VARIANTS)
def test_main_returns_2_with_one_line_and_no_traceback(
    good: Path, tmp_path: Path, variant: str, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "bad.parquet"
    VARIANTS[variant](good, path)
    for command in (c for c in COMMANDS if _applies(c, variant)):
        assert main(_args(command, path, tmp_path)) == 2, command
        out, err = capsys.readouterr()
        assert len(err.strip().splitlines()) == 1, (command, err)
        assert err.startswith("Error: ") and str(path) in err and "Traceback" not in err, (command, err)


@pytest.mark.parametrize(
    ("variant", "words"),
    [
        ("metadata not JSON", "metadata is not JSON"),
        ("metadata a JSON list", "is not a JSON object"),
        ("no axes", "no key 'axes'"),
        ("axis missing", "no list of values for axis 'k1'"),
        ("axis with NaN", r"key 'axes.k1\[0\]' must be a finite number, not NaN"),
        ("Parquet from pandas", "not a qcar-fast file"),
        ("text", "not a Parquet file"),
        ("folder", "is a folder"),
        ("missing", "no such file"),
        ("damaged pages", "damaged file"),
    ],
)
def test_read_run_says_what_is_wrong(good: Path, tmp_path: Path, variant: str, words: str) -> None:
    path = tmp_path / "bad.parquet"
    VARIANTS[variant](good, path)
    with pytest.raises(ParameterError, match=words):
        store.read_run(path)
        store.read_column(path, "body_acc_rms")


def test_a_good_file_reads_back(good: Path) -> None:
    run = store.read_run(good)
    assert run["axes"]["k1"] == [16000.0, 20000.0, 24000.0]
    df = pd.read_parquet(good)
    assert (store.read_column(good, "body_acc_rms") == df.body_acc_rms.to_numpy()).all()
    assert (store.read_column(good, "lifts_off") == df.lifts_off.to_numpy()).all()
    assert store.count_rows(good) == len(df) == 9
    got = pa.Table.from_batches(list(store.iter_batches(good, ["k1", "b1"], batch_rows=4)))
    assert got.column_names == ["k1", "b1"] and got["k1"].to_pylist() == df.k1.tolist()
