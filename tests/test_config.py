"""A study in a file: ``grid --config study.toml``, ``grid --from-file OLD.parquet`` and the same
for ``frequency`` (qcar_fast/study.py), through typer's runner.

The reference for every run from a file is the same run from options on the command line: the
metric columns must be equal bit for bit (compared as raw bytes, so NaN equals NaN).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from qcar_fast import engine, grid, metrics, store, study, sweep
from qcar_fast.cli import app

runner = CliRunner()
SHORT = ["--t-end", "0.2", "-q"]  # every grid here: 200 steps


def run(*args: str | Path) -> str:
    result = runner.invoke(app, [str(a) for a in args])
    assert result.exit_code == 0, result.output
    return result.output


def refused(*args: str | Path) -> str:
    """The one line a refused command prints (exit 2)."""
    result = runner.invoke(app, [str(a) for a in args])
    assert result.exit_code == 2, result.output
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: "), result.stderr
    return lines[0]


def columns(path: Path) -> dict[str, bytes]:
    """Every column's raw bytes (float bits, so NaN == NaN), by name."""
    table = pq.read_table(path)
    return {name: np.asarray(table[name].to_numpy(zero_copy_only=False)).tobytes() for name in table.column_names}


def assert_same_columns(a: Path, b: Path) -> None:
    ca, cb = columns(a), columns(b)
    assert list(ca) == list(cb)
    different = [name for name in ca if ca[name] != cb[name]]
    assert not different, f"columns differ: {different}"


def write(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


STUDY = """
n = 2
road = "bump"
tire = "contact"
[axes]
k1 = "16000:24000:3"
b1 = [1000, 1800]
speed = "2:20:3:log"
bump_height = -0.05
[solver]
dt = 0.0005
t_end = 0.2
metrics = "iso2631"
"""
SAME_OPTIONS = [
    "--n", "2", "--road", "bump", "--tire", "contact", "--k1", "16000:24000:3", "--b1", "1000,1800",
    "--speed", "2:20:3:log", "--bump-height=-0.05", "--dt", "0.0005", "--t-end", "0.2", "--metrics", "iso2631",
]  # fmt: skip


def changed(options: list[str], *pairs: str) -> list[str]:
    """``options`` with the values of ``pairs`` (option, value, ...) replaced or added: an option
    may be given only once on a command line."""
    out = list(options)
    for name, value in zip(pairs[::2], pairs[1::2], strict=True):
        names = {name, "--n"} if name in ("-n", "--n") else {name}
        at = next((i for i, o in enumerate(out) if o in names), None)
        if at is None:
            out += [name, value]
        else:
            out[at + 1] = value
    return out


def test_config_alone_equals_the_same_options(tmp_path: Path) -> None:
    config = write(tmp_path / "study.toml", STUDY)
    from_config = tmp_path / "from_config.parquet"
    run("grid", "--config", config, "-q", "-o", from_config)
    from_options = tmp_path / "options.parquet"
    run("grid", *SAME_OPTIONS, "-q", "-o", from_options)
    assert_same_columns(from_config, from_options)
    table = pq.read_table(from_config)
    assert len(table) == 2 * 3 * 2 * 3  # mu (n = 2), k1, b1, speed
    assert sorted(set(table["speed"].to_pylist())) == pytest.approx(np.geomspace(2, 20, 3), rel=1e-15)
    assert "body_vdv" in table.column_names  # the [solver] metrics set was used
    record = store.read_run(from_config)["study"]
    assert record["command"] == "grid" and record["config"] == STUDY
    assert record["config_file"] == str(config) and record["from_file"] is None


def test_options_override_the_file(tmp_path: Path) -> None:
    config = write(tmp_path / "study.toml", STUDY)
    out = tmp_path / "o.parquet"
    run("grid", "--config", config, "--k1", "20000", "-n", "3", "--metrics", "basic", "-q", "-o", out)
    table = pq.read_table(out)
    assert set(table["k1"].to_pylist()) == {20000.0}  # the option replaced the file's range
    assert sorted(set(table["mu"].to_pylist())) == [35.0, 40.0, 45.0]  # -n 3 on the default mu range
    assert sorted(set(table["b1"].to_pylist())) == [1000.0, 1800.0]  # the file's, not overridden
    assert "body_vdv" not in table.column_names
    reference = tmp_path / "r.parquet"
    options = changed(SAME_OPTIONS, "--k1", "20000", "-n", "3", "--metrics", "basic")
    run("grid", *options, "-q", "-o", reference)
    assert_same_columns(out, reference)


def test_an_option_equal_to_its_default_still_overrides(tmp_path: Path) -> None:
    """--road step is the default, but given it replaces the file's road (parameter source, not value)."""
    config = write(tmp_path / "s.toml", 'road = "sine"\nn = 2\n[solver]\nt_end = 0.2\n')
    out = tmp_path / "o.parquet"
    run("grid", "--config", config, "--road", "step", "-q", "-o", out)
    assert store.read_run(out)["road"]["kind"] == "step"


BAD = {
    "syntax": ("n = =", "not valid TOML"),
    "unknown key": ("colour = 1", "unknown key 'colour'"),
    "axis at top level": ("k1 = 20000", "k1 is an axis: put it in the [axes] table"),
    "unknown axis": ("[axes]\nk3 = 1", "unknown axis axes.k3"),
    "unknown solver key": ('[solver]\ndtype = "float32"', "unknown key solver.dtype"),
    "n wrong type": ('n = "3"', "n: must be an integer, not a string"),
    "n bad value": ("n = 0", "n: 0 must be >= 1"),
    "n boolean": ("n = true", "n: must be an integer, not a boolean"),
    "road": ('road = "moon"', "road: 'moon' is not one of"),
    "tire": ('tire = "slick"', "tire: 'slick' is not one of"),
    "axis wrong type": ("[axes]\nk1 = true", "axes.k1: must be a range string, a number or an array"),
    "axis date": ("[axes]\nk1 = 1979-05-27", "axes.k1: must be a range string"),
    "axis unreadable": ('[axes]\nk1 = "16000:"', "axes.k1: cannot read '16000:'"),
    "axis out of bounds": ("[axes]\nms = 1e9", "axes.ms: 1e+09 kg is outside the physical range"),
    "axis negative damping": ("[axes]\nb1 = -5", "axes.b1: -5 N*s/m: damping must be >= 0"),
    "axis of another road": ("[axes]\nspeed = 10", "axes.speed is an axis of the bump, iso8608 and profile roads"),
    "range count and n": ('n = 1\n[axes]\nk1 = "1e4:2e4"', "axes.k1: a range needs at least 2 points, got 1"),
    "half a bump stop": ("[axes]\nstop_gap = 0.01", "axes.stop_gap: a bump stop needs both"),
    "road extra": ('road_class = "C"', "road_class applies to road = iso8608 only"),
    "road class": ('road = "iso8608"\nroad_class = "Z"', "road_class: road class 'Z' is not an ISO 8608 class"),
    "class and gd0": ('road = "iso8608"\nroad_class = "C"\n[axes]\ngd0 = 1e-4', "give road_class or axes.gd0"),
    "seed": ('road = "iso8608"\nroad_seed = -1', "road_seed: -1 must be an integer >= 0"),
    "dt": ("[solver]\ndt = 0", "solver.dt: 0 s: must be a finite number > 0"),
    "t_end type": ('[solver]\nt_end = "5 s"', "solver.t_end: must be a number of seconds, not a string"),
    "method": ('[solver]\nmethod = "euler"', "solver.method: 'euler' is not one of auto, rk4"),
    "metrics": ('[solver]\nmetrics = ["body_acc_rms", "comfort"]', "solver.metrics: unknown metric 'comfort'"),
    "table not a table": ("axes = 3", "axes: must be a table ([axes]), not an integer"),
    "out": ('out = "elsewhere.parquet"', "out: a study file does not choose where results go"),
    "out URL": ('out = "memory://x/"', "out: a study file does not choose where results go"),
    "road_file": ('road = "profile"\nroad_file = "/etc/passwd"', "road_file: a study file names no file to read"),
    "sha256": ('road = "profile"\nroad_file_sha256 = "abc"', "road_file_sha256: must be 64 lowercase hexadecimal"),
    "nested": ("x = " + "[" * 5000 + "]" * 5000, "nested"),
}


@pytest.mark.parametrize("case", list(BAD), ids=list(BAD))
def test_every_bad_config_is_one_line_naming_file_and_key(tmp_path: Path, case: str) -> None:
    text, expected = BAD[case]
    config = write(tmp_path / "bad.toml", text + "\n")
    line = refused("grid", "--config", config, "-o", tmp_path / "x.parquet")
    assert line.startswith(f"Error: {config}: "), line
    assert expected in line, line
    assert not (tmp_path / "x.parquet").exists()


def test_unreadable_configs(tmp_path: Path) -> None:
    missing = tmp_path / "missing.toml"
    assert refused("grid", "--config", missing) == f"Error: study {missing}: no such file"
    binary = tmp_path / "latin1.toml"
    binary.write_bytes(b'road = "caf\xe9"\n')
    line = refused("grid", "--config", binary)
    assert line == f"Error: study {binary}: not UTF-8 text (byte 11 on line 1 is 0xe9); save it as UTF-8"


def test_a_cli_mistake_still_names_the_option(tmp_path: Path) -> None:
    config = write(tmp_path / "s.toml", "n = 2\n")
    line = refused("grid", "--config", config, "--speed", "10", "-o", tmp_path / "x.parquet")
    assert line == "Error: --speed is an axis of the bump, iso8608 and profile roads, not of --road step"


def test_from_file_repeats_the_run_bit_for_bit(tmp_path: Path) -> None:
    old, new = tmp_path / "old.parquet", tmp_path / "new.parquet"
    run("grid", *SAME_OPTIONS, "-q", "-o", old)
    run("grid", "--from-file", old, "-q", "-o", new)
    assert_same_columns(old, new)
    assert store.read_run(new)["study"]["from_file"] == str(old)
    # and again from the repeat: the stored study is the same settings
    assert store.read_run(new)["study"]["toml"] == store.read_run(old)["study"]["toml"]


def test_from_file_with_overrides_equals_the_changed_command(tmp_path: Path) -> None:
    old, new, reference = tmp_path / "old.parquet", tmp_path / "new.parquet", tmp_path / "ref.parquet"
    run("grid", *SAME_OPTIONS, "-q", "-o", old)
    run("grid", "--from-file", old, "-n", "3", "--b1", "1400", "--tire", "linear", "-q", "-o", new)
    run("grid", *changed(SAME_OPTIONS, "-n", "3", "--b1", "1400", "--tire", "linear"), "-q", "-o", reference)
    assert_same_columns(new, reference)
    assert set(pq.read_table(new)["b1"].to_pylist()) == {1400.0}


def test_config_and_from_file_together_layer_file_then_config_then_options(tmp_path: Path) -> None:
    """Decision: both are allowed; the stored study is the base, the config overrides it, the
    options override both."""
    old, new, reference = tmp_path / "old.parquet", tmp_path / "new.parquet", tmp_path / "ref.parquet"
    run("grid", *SAME_OPTIONS, "-q", "-o", old)
    config = write(tmp_path / "change.toml", '[axes]\nb1 = 1200\nk1 = "18000:22000:2"\n')
    run("grid", "--from-file", old, "--config", config, "--k1", "21000", "-q", "-o", new)
    run("grid", *changed(SAME_OPTIONS, "--b1", "1200", "--k1", "21000"), "-q", "-o", reference)
    assert_same_columns(new, reference)
    record = store.read_run(new)["study"]
    assert record["from_file"] == str(old) and record["config_file"] == str(config)


def test_from_file_refuses_files_without_a_study(tmp_path: Path) -> None:
    spec = grid.GridSpec.from_strings({}, 2)
    library = tmp_path / "library.parquet"  # written by a library call: no study stored
    sweep.write_grid(spec, library, engine.SolverConfig(t_end=0.2))
    line = refused("grid", "--from-file", library, "-o", tmp_path / "x.parquet")
    assert line == f"Error: {library}: this grid file has no stored study to repeat"
    older = tmp_path / "older.parquet"  # an older CLI file: no study, but its command line
    run_json = sweep.run_description(spec, engine.SolverConfig(t_end=0.2), "qcar-fast grid --n 2")
    table = pq.read_table(library)
    meta = {store.METADATA_KEY: json.dumps(run_json, sort_keys=True).encode()}
    pq.write_table(table.replace_schema_metadata(meta), older)
    assert "its command line was: qcar-fast grid --n 2" in refused("grid", "--from-file", older)
    text = write(tmp_path / "plain.parquet", "not parquet")
    assert refused("grid", "--from-file", text).startswith(f"Error: {text}: not a Parquet file")


@pytest.mark.slow
def test_frequency_config_from_file_and_refusals(tmp_path: Path) -> None:
    config = write(tmp_path / "f.toml", 'n = 3\nroad_class = "C"\n[axes]\nspeed = [10, 20]\nk1 = "1.6e4:2.4e4"\n')
    a, b, c = tmp_path / "a.parquet", tmp_path / "b.parquet", tmp_path / "c.parquet"
    run("frequency", "--config", config, "-o", a)
    run("frequency", "-n", "3", "--road-class", "C", "--speed", "10,20", "--k1", "1.6e4:2.4e4", "-o", b)
    assert_same_columns(a, b)
    run("frequency", "--from-file", a, "-o", c)
    assert_same_columns(a, c)
    # a frequency file is not a grid study, nor a grid file a frequency one
    assert "its study is a frequency study; repeat it with qcar-fast frequency --from-file" in refused(
        "grid", "--from-file", a, "-o", tmp_path / "x.parquet"
    )
    g = tmp_path / "g.parquet"
    run("grid", "-n", "2", *SHORT, "-o", g)
    assert "its study is a grid study" in refused("frequency", "--from-file", g, "-o", tmp_path / "y.parquet")
    # keys a frequency sweep cannot use
    solver = write(tmp_path / "s.toml", "[solver]\ndt = 0.001\n")
    assert "frequency has no such setting" in refused("frequency", "--config", solver)
    seed = write(tmp_path / "seed.toml", "road_seed = 3\n")
    assert "road_seed: frequency has no such setting" in refused("frequency", "--config", seed)


def test_describe_shows_the_stored_study(tmp_path: Path) -> None:
    config = write(tmp_path / "study.toml", STUDY)
    out = tmp_path / "o.parquet"
    run("grid", "--config", config, "-q", "-o", out)
    text = run("describe", out)
    assert f"study (--config {config}; repeat it with: qcar-fast grid --from-file {out} -o NEW):" in text
    assert '  k1 = "16000:24000:3"' in text and "  b1 = [1000.0, 1800.0]" in text
    assert "  bump_length = 0.5" in text  # defaults are written out: the study is complete
    spec = grid.GridSpec.from_strings({}, 2)
    library = tmp_path / "library.parquet"
    sweep.write_grid(spec, library, engine.SolverConfig(t_end=0.2))
    assert "study: none stored" in run("describe", library)


def test_a_dataset_stores_the_study_and_resumes_from_options(tmp_path: Path) -> None:
    folder = tmp_path / "ds"
    config = write(tmp_path / "study.toml", "n = 2\n[solver]\nt_end = 0.2\n")
    run("grid", "--config", config, "-q", "-o", f"{folder}/")
    manifest = json.loads((folder / store.MANIFEST_NAME).read_text())
    assert manifest["run"]["study"]["config_file"] == str(config)
    # the same settings from options: --resume accepts it (where the settings came from is not compared)
    output = run("grid", "-n", "2", "--t-end", "0.2", "-q", "--resume", "-o", f"{folder}/")
    assert "0 computed now" in output
    # a different setting is refused
    line = refused("grid", "-n", "3", "--t-end", "0.2", "-q", "--resume", "-o", f"{folder}/")
    assert "--resume refused" in line
    single = tmp_path / "single.parquet"
    run("grid", "--from-file", folder, "-q", "-o", single)
    assert_same_columns(single, folder / "part-000000.parquet")


def test_resolved_toml_reads_back_to_the_same_settings() -> None:
    """to_toml/parse_toml round trip."""
    settings = {
        "n": 7,
        "road": "profile",
        "tire": "linear",
        "road_file_sha256": "0" * 64,
        "axes.speed": "1:30:4:log",
        "axes.k1": "16000.0,20000.0",
        "axes.ms": "255.0",
        "solver.dt": 1e-4,
        "solver.t_end": 0.1 + 0.2,  # not a short decimal: repr must round-trip it
        "solver.method": "rk4-f32",
        "solver.metrics": "body_vdv,mtvv",
    }
    text = study.to_toml(settings, "test")
    back = study.parse_toml(text, "t.toml")
    assert back == settings
    assert metrics.select(back["solver.metrics"]) == (*metrics.BASIC, "body_vdv", "mtvv")


def test_library_files_are_unchanged_without_a_study() -> None:
    spec = grid.GridSpec.from_strings({}, 2)
    assert "study" not in sweep.run_description(spec, engine.SolverConfig(), None)


def test_a_measured_road_is_named_on_the_command_line_and_checked_on_repeat(tmp_path: Path) -> None:
    """A study never names a file to read: it stores the profile's sha256; a repeat needs
    --road-file, and a profile with other data is refused."""
    x = np.linspace(0.0, 50.0, 501)
    csv = tmp_path / "road.csv"
    np.savetxt(csv, np.c_[x, 0.01 * np.sin(x)], delimiter=",", header="x,z", comments="")
    a, b, c = tmp_path / "a.parquet", tmp_path / "b.parquet", tmp_path / "c.parquet"
    run("grid", "--road", "profile", "--road-file", csv, "--speed", "10", "-n", "2", *SHORT, "-o", a)
    toml = store.read_run(a)["study"]["toml"]
    assert "road_file" not in toml.replace("road_file_sha256", "") and str(csv) not in toml
    assert "road_file_sha256" in toml
    line = refused("grid", "--from-file", a, "-o", c)
    assert "give its profile with --road-file PATH" in line and not c.exists()
    run("grid", "--from-file", a, "--road-file", csv, "-q", "-o", b)
    assert_same_columns(a, b)
    np.savetxt(csv, np.c_[x, 0.02 * np.sin(x)], delimiter=",", header="x,z", comments="")
    line = refused("grid", "--from-file", a, "--road-file", csv, "-o", c)
    assert "holds other data than the study's profile" in line and not c.exists()


def test_road_class_and_gd0_the_later_layer_wins(tmp_path: Path) -> None:
    gd0_file = write(tmp_path / "f.toml", 'road = "iso8608"\n[axes]\ngd0 = 1e-4\n')
    s = study.resolve("grid", {"road_class": "D"}, gd0_file)
    assert "axes.gd0" not in s.settings and s.road_class == "D"
    class_file = write(tmp_path / "g.toml", 'road = "iso8608"\nroad_class = "C"\n')
    s = study.resolve("grid", {"axes.gd0": "1e-4"}, class_file)
    assert "road_class" not in s.settings and s.axis_texts()["gd0"] == "1e-4"
    assert "gd0 = 0.0001" in s.to_toml() and "road_class" not in s.to_toml()


def test_the_readme_study_runs(tmp_path: Path) -> None:
    readme = (Path(__file__).parents[1] / "docs" / "cli.md").read_text(encoding="utf-8")
    section = readme.split("### A study in a file", 1)[1]
    text = section.split("```toml\n", 1)[1].split("```", 1)[0]
    config = write(tmp_path / "study.toml", text)
    out = tmp_path / "x.parquet"
    run("grid", "--config", config, "-q", "-o", out)
    table = pq.read_table(out)
    assert len(table) == 3 * 5 * 4  # speed, k1 (n = 5), b1 (its own count)
    assert sorted(set(table["b1"].to_pylist())) == pytest.approx(np.geomspace(500, 4000, 4), rel=1e-15)
    assert "body_vdv" in table.column_names


K1 = st.floats(min_value=1e-3, max_value=1e9, allow_nan=False, allow_infinity=False)


@settings(max_examples=200, deadline=None)
@given(values=st.lists(K1, min_size=1, max_size=6, unique=True), ends=st.tuples(K1, K1), count=st.integers(2, 50))
def test_any_axis_written_as_toml_reads_back_to_the_same_floats(values, ends, count) -> None:
    """A list, a single number and a range, written by to_toml and read by parse_toml, give the
    same axis values bit for bit as the text the CLI would get."""
    lo, hi = ends
    texts = {"axes.k1": ",".join(repr(v) for v in values), "axes.b1": repr(values[0])}
    if lo != hi:
        texts["axes.k2"] = f"{lo!r}:{hi!r}:{count}:log"
    back = study.parse_toml(study.to_toml(texts, "t"), "t.toml")
    for key, text in texts.items():
        name = key.partition(".")[2]
        want = grid.Axis.parse(name, text, 3).values
        assert grid.Axis.parse(name, back[key], 3).values == want
