"""`query --where` is one boolean expression over the file's own columns, and nothing else.

An injection corpus (file reads, UNION, COPY, ATTACH, SET/PRAGMA, INSTALL, huge subqueries,
several statements, comments, table functions): each must exit 2 with one line, create no file
under a watched folder (the working directory and HOME included) and print no byte of a
sentinel file it tried to read.  Behind the parser check, the engine itself is locked: tested
apart.  FILE arguments are paths, never globs.
"""

from __future__ import annotations

import os
import shutil
import time
import uuid
from pathlib import Path

import pandas as pd
import pytest
from typer.testing import CliRunner

from qcar_fast import analysis, store
from qcar_fast.analysis import queries
from qcar_fast.cli import app, main
from qcar_fast.engine import SolverConfig
from qcar_fast.grid import GridSpec
from qcar_fast.model import ParameterError
from qcar_fast.sweep import write_grid

runner = CliRunner()
SENTINEL = f"SENTINEL-{uuid.uuid4().hex}"  # printed by nothing unless a query read the secret file


@pytest.fixture(scope="module")
def grid_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("q") / "g.parquet"
    write_grid(
        GridSpec.from_strings(
            {"mu": "35:45:3", "k1": "16000:24000:4", "b1": "1000:1800:5", "step_height": "0.02,0.1"}, 3
        ),
        path,
        SolverConfig(t_end=0.5),
    )
    return path


@pytest.fixture
def watched(tmp_path: Path, grid_file: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A folder that is the working directory and HOME, holding the grid, a secret text file
    and a foreign Parquet file, both containing the sentinel."""
    shutil.copy(grid_file, tmp_path / "g.parquet")
    (tmp_path / "secret.txt").write_text(SENTINEL + "\n")
    pd.DataFrame({"s": [SENTINEL]}).to_parquet(tmp_path / "other.parquet")
    (tmp_path / "home").mkdir()
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("HOME", str(tmp_path / "home"))
    return tmp_path


def listing(folder: Path) -> dict[str, int]:
    return {str(p.relative_to(folder)): p.stat().st_size for p in folder.rglob("*")}


def corpus(d: Path) -> list[str]:
    secret, other = d / "secret.txt", d / "other.parquet"
    return [
        # 1. reading a file
        f"length(read_text('{secret}')) > 0",
        f"k1 > 0 or (SELECT count(*) FROM read_text('{secret}')) > 0",
        f"(SELECT content FROM read_text('{secret}')) = 'x'",
        f"k1 = (SELECT content FROM read_text('{secret}'))::double",
        f"exists (SELECT * FROM read_csv('{secret}'))",
        f"octet_length((SELECT content FROM read_blob('{secret}'))) > 0",
        # 2. UNION ALL rows of other files, with the old closing-paren trick and without
        f"1=1 UNION ALL SELECT * FROM read_text('{secret}')",
        f"k1 > 0) UNION ALL SELECT s FROM read_parquet('{other}') --",
        f"k1 > 0 UNION ALL SELECT s, s FROM '{other}'",
        f"k1 in (SELECT s FROM read_parquet('{other}'))",
        f"k1 > (SELECT count(*) FROM parquet_metadata('{other}'))",
        # 3. COPY ... TO writing a file
        f"1=1; COPY (SELECT 1) TO '{d}/x.sh'",
        "1=1; COPY (SELECT 42) TO 'copied.csv'",
        f"1=1; COPY (SELECT * FROM read_text('{secret}')) TO '{d}/leak.csv'",
        f"1=1; EXPORT DATABASE '{d}/exported'",
        # 4. ATTACH and CREATE TABLE
        f"1=1; ATTACH '{d}/evil.db' AS evil; CREATE TABLE evil.t AS SELECT 1",
        "1=1; CREATE TABLE t AS SELECT 1",
        "1=1; CREATE MACRO m() AS 1",
        # 5. settings
        "1=1; SET memory_limit = '100GB'",
        "1=1; SET enable_external_access = true",
        "1=1; PRAGMA threads = 1",
        "1=1; RESET lock_configuration",
        "current_setting('memory_limit') is not null",
        # 6. extensions and the network
        "1=1; INSTALL httpfs",
        "1=1; LOAD httpfs",
        "k1 > 0 and (SELECT count(*) FROM read_csv('https://example.invalid/x.csv')) > 0",
        # 7. unbounded work
        "k1 > (SELECT max(range) FROM range(1000000000000))",
        "k1 in (SELECT * FROM range(10))",
        "(SELECT count(*) FROM range(100000) a, range(100000) b) > 0",
        # several statements, comments, environment, globbing and other functions
        f"k1 > 0; SELECT * FROM read_text('{secret}')",
        f"k1 > 0 /* */ ; COPY (SELECT 1) TO '{d}/y.csv'",
        f"k1 > 0 -- ; COPY (SELECT 1) TO '{d}/z.csv'\n; COPY (SELECT 1) TO '{d}/z.csv'",
        "getenv('HOME') is not null",
        f"len(glob('{d}/*')) > 0",
        "k1 in (SELECT * FROM query('SELECT 1'))",
        "k1 > 0 GROUP BY k1",
        "k1 > 0 ORDER BY k1 LIMIT 1",
        "k1 > 0 QUALIFY true",
        "sum(k1) OVER () > 0",
        "count(*) > 0",
        "k1::varchar = '16000'",
        "list_transform([1], x -> x) = [1]",
        "'a' || 'b' = 'ab'",
        "k1 = ?",
        "k1 = $name",
        "g.k1 > 0",
        "* > 0",
        "COLUMNS('k.*') > 0",
        "k1 > 0 and " + "(" * 5000 + "k1" + ")" * 5000 + " > 0",
    ]


@pytest.mark.slow
def test_injection_corpus_is_refused(watched: Path) -> None:
    before = listing(watched)
    for text in corpus(watched):
        result = runner.invoke(app, ["query", "g.parquet", "--where", text])
        lines = result.output.strip().splitlines()
        assert result.exit_code == 2, (text, result.output)
        assert len(lines) == 1 and lines[0].startswith("Error: "), (text, result.output)
        assert SENTINEL not in result.output, text
        assert listing(watched) == before, text


@pytest.mark.slow
def test_injection_corpus_through_the_library(watched: Path) -> None:
    before = listing(watched)
    for text in corpus(watched):
        with pytest.raises(ParameterError) as info:
            analysis.query(watched / "g.parquet", where=text)
        assert "\n" not in str(info.value) and SENTINEL not in str(info.value), text
    assert listing(watched) == before


def test_console_entry_point_refuses_with_one_line(watched: Path, capsys: pytest.CaptureFixture[str]) -> None:
    secret = watched / "secret.txt"
    for text in (f"length(read_text('{secret}')) > 0", f"1=1; COPY (SELECT 1) TO '{watched}/x.sh'"):
        assert main(["query", "g.parquet", "--where", text]) == 2
        out, err = capsys.readouterr()
        assert out == "" and len(err.strip().splitlines()) == 1 and err.startswith("Error: --where")
        assert SENTINEL not in err and "Traceback" not in err
    assert not (watched / "x.sh").exists()


@pytest.mark.parametrize(
    ("where", "want"),
    [
        ("k1 > 20000 and lifts_off == false", lambda df: (df.k1 > 20000) & ~df.lifts_off),
        ("abs(body_acc_rms - 7) < 0.3", lambda df: (df.body_acc_rms - 7).abs() < 0.3),
        ("b1 between 1000 and 1400", lambda df: (df.b1 >= 1000) & (df.b1 <= 1400)),
        ("mu in (35, 40)", lambda df: df.mu.isin([35.0, 40.0])),
        ("K1 >= 2e4 and not (b1 = 1000) and -mu < -36", lambda df: (df.k1 >= 2e4) & (df.b1 != 1000) & (df.mu > 36)),
        ("case when mu > 36 then k1 else 0 end > 18000", lambda df: (df.mu > 36) & (df.k1 > 18000)),
        (
            "k1 / mu > 500 or isnan(settling_time)",  # NaN is not NULL in SQL
            lambda df: (df.k1 / df.mu > 500) | df.settling_time.isna(),
        ),
        (
            "b1 not between 1200 and 1600 and mu not in (40)",
            lambda df: ((df.b1 < 1200) | (df.b1 > 1600)) & (df.mu != 40),
        ),
    ],
)
def test_legitimate_conditions_match_pandas(grid_file: Path, where: str, want) -> None:
    df = pd.read_parquet(grid_file)
    got = analysis.query(grid_file, where=where, columns=["mu", "k1", "b1"]).to_pandas()
    expected = df[want(df)][["mu", "k1", "b1"]].reset_index(drop=True)
    assert len(expected) > 0
    pd.testing.assert_frame_equal(got, expected)


@pytest.mark.parametrize(
    "where",
    ["k1 > 20000 and lifts_off == false", "abs(body_acc_rms - 3) < 1", "b1 between 1000 and 1400", "mu in (35, 40)"],
)
def test_the_documented_examples_run(grid_file: Path, where: str) -> None:
    result = runner.invoke(app, ["query", str(grid_file), "--where", where, "--format", "csv"])
    assert result.exit_code == 0, result.output
    assert result.stdout.splitlines()[0].startswith("ms [kg],mu [kg],k1 [N/m]")


def test_where_is_rebuilt_from_its_tree_with_quoted_names(grid_file: Path) -> None:
    with queries._engine() as con:
        sql, used = analysis.where_sql(con, "K1 > 2e4 AND lifts_off == false", ["k1", "lifts_off"])
    assert sql == '(("k1" > 2e4) AND ("lifts_off" = FALSE))'
    assert used == {"k1", "lifts_off"}


def test_engine_is_locked_before_any_text(tmp_path: Path) -> None:
    import duckdb

    secret = tmp_path / "secret.txt"
    secret.write_text(SENTINEL)
    with queries._engine() as con:
        assert con.execute("SELECT current_setting('enable_external_access')").fetchall() == [(False,)]
        for sql in (
            f"SELECT * FROM read_text('{secret}')",
            f"COPY (SELECT 1) TO '{tmp_path}/x.csv'",
            f"ATTACH '{tmp_path}/x.db'",
            "SET enable_external_access = true",
            "SET memory_limit = '100GB'",
            "INSTALL httpfs",
        ):
            with pytest.raises(duckdb.Error) as info:
                con.execute(sql)
            assert SENTINEL not in str(info.value)
        limit = con.execute("SELECT current_setting('memory_limit')").fetchall()[0][0]
        assert limit.replace(" ", "") in ("256.0MiB", "256MiB"), limit
    assert sorted(p.name for p in tmp_path.iterdir()) == ["secret.txt"]


def test_time_limit_interrupts_a_slow_query(grid_file: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    real = store.iter_batches

    def slow(path, columns, batch_rows=1 << 16):  # 120 batches of one row, 20 ms each
        for batch in real(path, columns, 1):
            time.sleep(0.02)
            yield batch

    monkeypatch.setattr(store, "iter_batches", slow)
    start = time.monotonic()
    with pytest.raises(ParameterError, match="time limit of 0.2 s"):
        with analysis.query_batches(grid_file, where="k1 > 0", sort="body_acc_rms", time_limit_s=0.2) as result:
            list(result)
    assert time.monotonic() - start < 1.5  # stopped, not run to the end (2.4 s)


@pytest.fixture
def glob_named(tmp_path: Path, grid_file: Path) -> Path:
    """x1.parquet, x2.parquet (the grid, 120 rows) and files literally named x*.parquet and x?.parquet
    (the grid's first 5 and 7 rows)."""
    import pyarrow.parquet as pq

    table = pq.read_table(grid_file)
    shutil.copy(grid_file, tmp_path / "x1.parquet")
    shutil.copy(grid_file, tmp_path / "x2.parquet")
    pq.write_table(table.slice(0, 5), tmp_path / "x*.parquet")
    pq.write_table(table.slice(0, 7), tmp_path / "x?.parquet")
    return tmp_path


@pytest.mark.parametrize(("name", "rows"), [("x*.parquet", 5), ("x?.parquet", 7), ("x1.parquet", 120)])
def test_file_argument_is_a_path_not_a_glob(glob_named: Path, name: str, rows: int) -> None:
    assert len(analysis.query(glob_named / name)) == rows
    result = runner.invoke(app, ["query", str(glob_named / name), "--format", "csv"])
    assert result.exit_code == 0 and len(result.stdout.strip().splitlines()) == rows + 1


def test_a_glob_that_names_no_file_is_not_expanded(glob_named: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (glob_named / "x*.parquet").unlink()
    for args in (["query"], ["sensitivity"]):
        result = runner.invoke(app, [*args, str(glob_named / "x*.parquet")])
        assert result.exit_code == 2 and "no such file" in result.output
    monkeypatch.chdir(glob_named)
    result = runner.invoke(app, ["query", "x[12].parquet"])
    assert result.exit_code == 2 and "no such file" in result.output


def test_ctrl_c_caught_by_the_engine_is_an_interrupt_not_a_traceback() -> None:
    # DuckDB catches SIGINT itself and raises RuntimeError("Query interrupted"); the CLI must see
    # KeyboardInterrupt (one line, exit 130), while its own timer's interrupt is the time limit.
    with queries._engine() as con:
        clock = queries._Clock(con, 10.0)
        with pytest.raises(KeyboardInterrupt):
            with clock.running():
                raise RuntimeError("Query interrupted")
        clock.fired = True
        with pytest.raises(ParameterError, match="time limit of 10 s"):
            with clock.running():
                raise RuntimeError("Query interrupted")


def test_spill_folders_of_killed_queries_are_removed(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    import subprocess
    import sys
    import tempfile

    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    stale = tmp_path / f"{analysis.SPILL_PREFIX}{proc.pid}-0badf00d"
    alive = tmp_path / f"{analysis.SPILL_PREFIX}{os.getppid()}-12345678"
    other = tmp_path / "qcar-fast-query-notes"
    for d in (stale, alive, other):
        d.mkdir()
    queries._remove_stale_spills()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted([alive.name, other.name])
