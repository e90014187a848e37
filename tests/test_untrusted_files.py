"""Every file is untrusted input: crafted grid files, stored studies, datasets, manifests,
partitions, studies and road files, run through every command that reads them.

Each case asserts what the README's "Safety" section promises: exit code 1 or 2 with one line
and no traceback (or success where the file is harmless), nothing created or deleted outside
what the command names (the folder tree is compared before and after), no control characters
or live HTML in what is printed or written, and an answer within a time bound.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import time
from collections.abc import Callable
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from qcar_fast import dataset, escape, store, untrusted
from qcar_fast.cli import app
from qcar_fast.engine import SolverConfig
from qcar_fast.grid import GridSpec
from qcar_fast.model import ParameterError

runner = CliRunner()
CONTROL = re.compile("[\x00-\x08\x0b-\x1f\x7f-\x9f\u202a-\u202e\u2066-\u2069]")


def tree(root: Path) -> dict[str, int]:
    """Every path below ``root`` (and ``root``'s siblings' names) with its size: what changed."""
    out = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            out[str(p.relative_to(root))] = p.lstat().st_size if not p.is_dir() else -1
    return out


def invoke(args: list[str], seconds: float = 60.0) -> tuple[int, str]:
    start = time.monotonic()
    result = runner.invoke(app, [str(a) for a in args])
    assert time.monotonic() - start < seconds, ("too slow", args)
    assert result.exception is None or isinstance(result.exception, SystemExit), (args, result.exception)
    output = result.stdout + result.stderr
    assert "Traceback" not in output, output
    assert not CONTROL.search(output), ("control characters printed", output)
    return result.exit_code, output


def refused(args: list[str], words: str | None = None) -> str:
    code, output = invoke(args)
    lines = [line for line in output.strip().splitlines() if line]
    assert code in (1, 2), (args, output)
    assert len(lines) == 1 and lines[0].startswith("Error: "), output
    if words is not None:
        assert words in lines[0], lines[0]
    return lines[0]


SPEC = GridSpec.from_strings({"mu": "40", "k1": "16000:24000:3", "b1": "1000:1800:3"}, 3)
SHORT = SolverConfig(t_end=0.2)
GRID = ["grid", "-n", "3", "--mu", "40", "--k1", "16000:24000:3", "--b1", "1000:1800:3", "--t-end", "0.2", "-q"]


@pytest.fixture(scope="module")
def good(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("good") / "g.parquet"
    assert runner.invoke(app, [*GRID, "-o", str(path)]).exit_code == 0
    return path


@pytest.fixture(scope="module")
def good_dataset(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("good") / "ds"
    dataset.write_dataset(SPEC, folder, SHORT, chunk_rows=4, partition_rows=4)  # 3 partitions
    return folder


def with_run(good: Path, path: Path, change: Callable[[dict], object]) -> Path:
    table = pq.read_table(good)
    run = json.loads(table.schema.metadata[store.METADATA_KEY])
    new = change(run)
    pq.write_table(table.replace_schema_metadata({store.METADATA_KEY: json.dumps(new)}), path)
    return path


def reading_commands(path: Path, out: Path) -> list[list[str]]:
    return [
        ["describe", path],
        ["query", path, "--limit", "3"],
        ["sensitivity", path],
        ["report", path, "-o", out / "rep"],
        ["explore", path, "-o", out / "e.html"],
        ["plot", "pareto", path, "-o", out / "p.png"],
        ["grid", "--from-file", path, "-o", out / "again.parquet"],
    ]


# ---------------------------------------------------------------------------------------------
# 1. a stored study chooses no output and no file to read


@pytest.mark.parametrize(
    "line",
    ['out = "/tmp/elsewhere.parquet"', 'out = "../elsewhere/"', 'out = "memory://x/"', 'road_file = "/etc/passwd"'],
)
def test_a_stored_study_never_chooses_an_output_or_a_file_to_read(good: Path, tmp_path: Path, line: str) -> None:
    def plant(run: dict) -> dict:
        run["study"] = {**run["study"], "toml": line + "\n" + run["study"]["toml"]}
        return run

    crafted = with_run(good, tmp_path / "c.parquet", plant)
    before = tree(tmp_path.parent)
    message = refused(["grid", "--from-file", crafted, "-q"])
    assert "root:" not in message  # /etc/passwd's first line is never echoed
    assert tree(tmp_path.parent) == before
    assert not Path("/tmp/elsewhere.parquet").exists()


def test_a_stored_profile_study_needs_the_profile_typed(tmp_path: Path) -> None:
    csv = tmp_path / "road.csv"
    csv.write_text("x,z\n0,0\n1,0.01\n50,0\n")
    old = tmp_path / "old.parquet"
    code, out = invoke(["grid", "--road", "profile", "--road-file", csv, "--speed", "5", "-n", "2", "--t-end", "0.1"]
                       + ["-q", "-o", old])  # fmt: skip
    assert code == 0, out
    assert str(csv) not in store.read_run(old)["study"]["toml"]
    refused(["grid", "--from-file", old, "-o", tmp_path / "new.parquet"], "give its profile with --road-file")


# ---------------------------------------------------------------------------------------------
# 2 and 12. resume and any write remove only the tool's own temporary names


def test_resume_never_deletes_a_users_dotfiles(good_dataset: Path, tmp_path: Path) -> None:
    folder = tmp_path / "ds"
    shutil.copytree(good_dataset, folder)
    mine = [".notes.txt.partial-999999-ab.txt", ".thesis.tex.partial-999998.tex", ".part-1.parquet.partial-9-ab"]
    for name in mine:
        (folder / name).write_text("my work")
    dead = 2**22 + 12345  # above pid_max's default: no such process
    debris = folder / f".part-000001.parquet.partial-{dead}-0badf00d.parquet"
    debris.write_bytes(b"half")
    dataset.write_dataset(SPEC, folder, SHORT, chunk_rows=4, partition_rows=4, resume=True)
    for name in mine:
        assert (folder / name).read_text() == "my work"
    assert not debris.exists()


def test_dataset_temp_names_are_exact() -> None:
    assert store.dataset_temp_pid(".part-000001.parquet.partial-42-0badf00d.parquet") == 42
    assert store.dataset_temp_pid(f".{store.MANIFEST_NAME}.partial-7-12345678.json") == 7
    for name in (".notes.txt.partial-999999-ab.txt", ".part-1.parquet.partial-4-ab.parquet", ".x.partial-1.x"):
        assert store.dataset_temp_pid(name) is None


def test_a_folder_of_dotfiles_is_not_empty_for_a_plain_path_or_a_url(tmp_path: Path) -> None:
    for target in (tmp_path / "a", tmp_path / "b"):
        target.mkdir()
        (target / ".bashrc").write_text("keep")
    base = ["grid", "-n", "2", "--t-end", "0.1", "-q"]
    refused([*base, "-o", f"{tmp_path / 'a'}/"], "is not a qcar-fast dataset")
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == [".bashrc"]
    pytest.importorskip("fsspec")  # a URL needs the Dask extra, which the README's test command alone does not install
    refused([*base, "-o", f"file://{tmp_path / 'b'}/"], "is not a qcar-fast dataset")
    assert sorted(p.name for p in (tmp_path / "b").iterdir()) == [".bashrc"]


# ---------------------------------------------------------------------------------------------
# 3. partitions whose schema differs from the first


def _retype(table: pa.Table) -> pa.Table:
    i = table.schema.get_field_index("body_acc_rms")
    f = table.schema.field(i)
    return table.set_column(i, f.with_type(pa.string()), table.column(i).cast(pa.string()))


def _drop(table: pa.Table) -> pa.Table:
    return table.drop(["body_acc_rms"])


def _reorder(table: pa.Table) -> pa.Table:
    names = table.column_names
    names[-1], names[-2] = names[-2], names[-1]
    return table.select(names)


def _bool_as_float(table: pa.Table) -> pa.Table:
    i = table.schema.get_field_index("lifts_off")
    f = table.schema.field(i)
    return table.set_column(i, f.with_type(pa.float64()), table.column(i).cast(pa.float64()))


def _other_unit(table: pa.Table) -> pa.Table:
    i = table.schema.get_field_index("body_acc_rms")
    f = table.schema.field(i)
    return table.set_column(i, f.with_metadata({"unit": "g", "description": "x"}), table.column(i))


@pytest.mark.slow
@pytest.mark.parametrize("change", [_retype, _drop, _reorder, _bool_as_float, _other_unit])
def test_a_partition_of_another_schema_is_refused_by_every_reader(
    good_dataset: Path, tmp_path: Path, change: Callable[[pa.Table], pa.Table]
) -> None:
    folder = tmp_path / "ds"
    shutil.copytree(good_dataset, folder)
    part = folder / "part-000001.parquet"
    pq.write_table(change(pq.read_table(part)), part)
    out = tmp_path / "out"
    out.mkdir()
    before = tree(tmp_path)
    for args in reading_commands(folder, out):
        refused(args, "part-000001.parquet")
    assert tree(tmp_path) == before


# ---------------------------------------------------------------------------------------------
# 4. markup and escapes in metadata never reach a sink live

EVIL = "x`<img src=x onerror=alert(1)>`<script>alert(2)</script>\x1b]0;pwned\x07\x1b[2J\u202e"


@pytest.mark.slow
def test_markup_and_escapes_in_metadata_are_escaped_everywhere(good: Path, tmp_path: Path) -> None:
    def plant(run: dict) -> dict:
        run["command"] = EVIL
        run["version"] = "0.1<script>"
        run["laws"] = {**run["laws"], "tire": EVIL}
        run["road"] = {**run["road"], "kind": EVIL}
        run["solver"] = {**run["solver"], "method": EVIL}
        return run

    evil_dir = tmp_path / "d<!--<script>"
    evil_dir.mkdir()
    crafted = with_run(good, evil_dir / "g`<b>.parquet", plant)
    code, out = invoke(["describe", crafted])
    assert code == 0 and "\\x1b" in out
    code, out = invoke(["report", crafted, "-o", tmp_path / "rep"])
    assert code == 0, out
    md = (tmp_path / "rep" / "report.md").read_text()
    outside_code = re.sub(r"(`+)(.+?)(?<!`)\1(?!`)", "", md)  # code spans render their text literally
    assert "<" not in outside_code and not CONTROL.search(md)
    assert "`<img" not in outside_code
    code, out = invoke(["explore", crafted, "-o", tmp_path / "e.html"])
    assert code == 0, out
    page = (tmp_path / "e.html").read_text()
    data = page.split("id='qcar-data'>", 1)[1].split("</script>", 1)[0]
    assert "<" not in data and ">" not in data  # no string can end the data script or open a comment
    assert "<!--<script>" not in page


@given(st.text())
@settings(max_examples=300, deadline=None)
def test_escaping_functions_are_total_and_safe(text: str) -> None:
    assert not CONTROL.search(escape.terminal(text)) and "\n" not in escape.one_line(text)
    md = escape.markdown(text)
    assert "<" not in md and ">" not in md and not CONTROL.search(md) and "\n" not in md
    code = escape.markdown_code(text)
    fence = re.match(r"`+", code).group(0)
    assert code.endswith(fence) and fence not in code[len(fence) : -len(fence)]
    assert "<" not in escape.html(text) and '"' not in escape.html(text)
    assert "<" not in escape.script_json(text) and json.loads(escape.script_json(text)) == text
    assert not escape.csv_cell(text).startswith(escape.FORMULA_START)


# ---------------------------------------------------------------------------------------------
# 5. files that would block or never end


@pytest.mark.parametrize("make", ["fifo", "zero"])
def test_a_fifo_or_a_device_is_refused_at_once(tmp_path: Path, make: str) -> None:
    if make == "fifo":
        target = tmp_path / "f"
        os.mkfifo(target)
    else:
        target = Path("/dev/zero")
    for args in (
        ["grid", "--config", target, "-q"],
        ["grid", "--road", "profile", "--road-file", target, "--speed", "1", "-q"],
        ["describe", target],
        ["query", target],
    ):
        refused(args, "regular file" if make == "fifo" else None)


def test_a_fifo_in_place_of_a_partition_does_not_hang_resume(good_dataset: Path, tmp_path: Path) -> None:
    folder = tmp_path / "ds"
    shutil.copytree(good_dataset, folder)
    manifest = json.loads((folder / store.MANIFEST_NAME).read_text())
    del manifest["done"]["1"]
    (folder / store.MANIFEST_NAME).write_text(json.dumps(manifest))
    (folder / "part-000001.parquet").unlink()
    os.mkfifo(folder / "part-000001.parquet")
    start = time.monotonic()
    with pytest.raises(ParameterError, match="not a regular file"):
        dataset.write_dataset(SPEC, folder, SHORT, chunk_rows=4, partition_rows=4, resume=True)
    assert time.monotonic() - start < 30
    refused(["query", folder], "incomplete dataset")


# ---------------------------------------------------------------------------------------------
# 7 and 8. manifests and metadata of the wrong shape or with counts that do not add up


def _manifest_variants() -> dict[str, Callable[[dict], dict]]:
    def set_plan(**kw: object) -> Callable[[dict], dict]:
        return lambda m: {**m, "plan": {**m["plan"], **kw}}

    return {
        "partitions 10**8": set_plan(partitions=10**8),
        "partitions 0": set_plan(partitions=0),
        "rows 10**12": set_plan(rows=10**12),
        "partition_rows 0": set_plan(partition_rows=0),
        "done key abc": lambda m: {**m, "done": {**m["done"], "abc": {"rows": 4}}},
        "done index too large": lambda m: {**m, "done": {**m["done"], "99": {"rows": 4}}},
        "done rows wrong": lambda m: {**m, "done": {**m["done"], "0": {"rows": 10**9}}},
        "done a list": lambda m: {**m, "done": [0, 1, 2]},
        "run laws a list": lambda m: {**m, "run": {**m["run"], "laws": ["contact"]}},
        "run road a string": lambda m: {**m, "run": {**m["run"], "road": "step"}},
        "nested deep": lambda m: {**m, "run": {**m["run"], "x": json.loads("[" * 40 + "]" * 40)}},
        "format 2": lambda m: {**m, "format": 2},
    }


@pytest.mark.parametrize("variant", list(_manifest_variants()))
def test_a_crafted_manifest_is_refused_by_every_reader(good_dataset: Path, tmp_path: Path, variant: str) -> None:
    folder = tmp_path / "ds"
    shutil.copytree(good_dataset, folder)
    manifest = json.loads((folder / store.MANIFEST_NAME).read_text())
    (folder / store.MANIFEST_NAME).write_text(json.dumps(_manifest_variants()[variant](manifest)))
    out = tmp_path / "out"
    out.mkdir()
    before = tree(tmp_path)
    for args in reading_commands(folder, out)[:4]:
        refused(args, str(folder))
    assert tree(tmp_path) == before


METADATA_VARIANTS: dict[str, Callable[[dict], object]] = {
    "laws a list": lambda r: {**r, "laws": ["contact"]},
    "laws null": lambda r: {**r, "laws": None},
    "road a string": lambda r: {**r, "road": "step"},
    "solver a list": lambda r: {**r, "solver": [1, 2]},
    "axis a string": lambda r: {**r, "axes": {**r["axes"], "k1": "16000:24000"}},
    "study a string": lambda r: {**r, "study": "grid"},
    "study toml a number": lambda r: {**r, "study": {**r["study"], "toml": 3}},
    "columns a list": lambda r: {**r, "columns": [1]},
    "metrics a string": lambda r: {**r, "metrics": "basic"},
    "kind unknown": lambda r: {**r, "kind": "moon"},
    "version a dict": lambda r: {**r, "version": {}},
    "command a number": lambda r: {**r, "command": 5},
    "nested deep": lambda r: {**r, "x": json.loads("[" * 40 + "]" * 40)},
    "no axis order": lambda r: {k: v for k, v in r.items() if k != "axis_order"},
}


@pytest.mark.slow
@pytest.mark.parametrize("variant", list(METADATA_VARIANTS))
def test_metadata_of_the_wrong_type_is_one_line_naming_the_key(good: Path, tmp_path: Path, variant: str) -> None:
    crafted = with_run(good, tmp_path / "c.parquet", METADATA_VARIANTS[variant])
    out = tmp_path / "out"
    out.mkdir()
    before = tree(tmp_path)
    for args in reading_commands(crafted, out)[:4] + reading_commands(crafted, out)[-1:]:
        refused(args, str(crafted))
    assert tree(tmp_path) == before


def test_a_file_without_its_axis_order_is_damaged(good: Path, tmp_path: Path) -> None:
    # the axis columns' order is never guessed (no default order for old files)
    crafted = with_run(good, tmp_path / "c.parquet", METADATA_VARIANTS["no axis order"])
    refused(["describe", crafted], "damaged qcar-fast file: its metadata has no 'axis_order' list")


def test_a_text_column_or_an_odd_name_is_not_a_qcar_fast_column(good: Path, tmp_path: Path) -> None:
    table = pq.read_table(good)
    odd = table.rename_columns([*table.column_names[:-1], "=cmd|' /C calc'!A0"])
    pq.write_table(odd, tmp_path / "odd.parquet")
    refused(["query", tmp_path / "odd.parquet"], "not a qcar-fast file")
    pq.write_table(_retype(table), tmp_path / "text.parquet")
    refused(["query", tmp_path / "text.parquet"], "column body_acc_rms is string")


def test_the_validator_names_the_key_on_random_metadata() -> None:
    with pytest.raises(ParameterError, match=r"key 'solver.dt_s' must be a finite number"):
        untrusted.validate({"axes": {}, "solver": {"dt_s": "1"}}, untrusted.RUN, "f")
    with pytest.raises(ParameterError, match=r"key 'axes.k1\[1\]' must be a finite number, not NaN"):
        untrusted.validate({"axes": {"k1": [1.0, float("nan")]}}, untrusted.RUN, "f")


JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=8),
    lambda children: st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=8), children, max_size=4),
    max_leaves=20,
)


@pytest.mark.slow
@given(st.dictionaries(st.sampled_from(["axes", "laws", "road", "solver", "study", "kind", "x"]), JSON_VALUES))
@settings(max_examples=300, deadline=None)
def test_the_validator_accepts_or_refuses_with_one_line(run: dict) -> None:
    try:
        untrusted.validate(run, untrusted.RUN, "f.parquet")
    except ParameterError as err:
        assert str(err).startswith("f.parquet") and "\n" not in str(err)


# ---------------------------------------------------------------------------------------------
# 11. outputs checked before the work


@pytest.mark.parametrize("kind", ["folder", "dangling symlink", "fifo"])
def test_an_output_that_cannot_be_written_is_refused_before_the_work(good: Path, tmp_path: Path, kind: str) -> None:
    for name, args in (
        ("e.html", ["explore", good]),
        ("p.png", ["plot", "pareto", good]),
        ("q.csv", ["query", good]),
        ("g.parquet", ["grid", "-n", "2", "--t-end", "0.1", "-q"]),
    ):
        if kind == "folder" and name == "g.parquet":
            continue  # an existing folder is a dataset's place for grid (documented)
        target = tmp_path / name
        if kind == "folder":
            target.mkdir()
        elif kind == "fifo":
            os.mkfifo(target)
        else:
            target.symlink_to(tmp_path / "missing" / name)
        refused([*args, "-o", target, "-f"])
        assert not list(tmp_path.glob(".*partial*"))


def test_a_partition_that_is_a_link_elsewhere_is_refused(good_dataset: Path, tmp_path: Path) -> None:
    """A dataset's files are regular files written by qcar-fast: a link planted in the folder
    never makes a reader open a file the user did not name."""
    folder = tmp_path / "ds"
    shutil.copytree(good_dataset, folder)
    outside = tmp_path / "elsewhere.parquet"
    shutil.copy(folder / "part-000001.parquet", outside)
    (folder / "part-000001.parquet").unlink()
    (folder / "part-000001.parquet").symlink_to(outside)
    refused(["query", folder], "part-000001.parquet is not a regular file")
    with pytest.raises(ParameterError, match="not a regular file"):
        dataset.write_dataset(SPEC, folder, SHORT, chunk_rows=4, partition_rows=4, resume=True)
    assert (folder / "part-000001.parquet").is_symlink()


def test_axes_that_the_rows_do_not_hold_are_one_line(tmp_path: Path) -> None:
    """Metadata levels that no row has (found by fuzzing: plot carpet raised IndexError)."""
    made = tmp_path / "g.parquet"
    args = ["grid", "--mu", "35,45", "--k1", "16000,24000", "--b1", "1000,1800", "--t-end", "0.1", "-q"]
    assert runner.invoke(app, [*args, "-o", str(made)]).exit_code == 0

    def shift(run: dict) -> dict:
        run["axes"]["mu"][0] = 1.5  # the held level of the carpet: no row has it
        return run

    crafted = with_run(made, tmp_path / "c.parquet", shift)
    carpet = ["plot", "carpet", crafted, "--x", "body_acc_rms", "--y", "tire_load_ratio_peak", "-o", tmp_path / "c.png"]
    refused(carpet, "no rows at the levels its metadata lists")
    for args in (["plot", "pareto", crafted, "-o", tmp_path / "p.png"], ["sensitivity", crafted]):
        assert invoke(args)[0] in (0, 1, 2)  # answered or refused, never a traceback
