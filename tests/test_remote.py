"""Datasets at an fsspec URL (remote.py): the same bytes as a local dataset, through fsspec's
local (``file://``) and in-memory (``memory://``) filesystems, resume after an interruption, no
temporary object left behind, and one-line refusals.  Skipped without fsspec (it comes with the
Dask extra)."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from qcar_fast import dataset, remote, store
from qcar_fast.cli import app
from qcar_fast.engine import SolverConfig
from qcar_fast.grid import GridSpec
from qcar_fast.model import ParameterError

fsspec = pytest.importorskip("fsspec")
from fsspec.implementations.memory import MemoryFileSystem  # noqa: E402  (needs fsspec)

SPEC = GridSpec.from_strings({"mu": "35:45:8", "k1": "16000:24000:8", "b1": "1000:1800:16"}, 3)  # 1024 rows
SOLVER = SolverConfig(t_end=1.0)
CHUNK, PART = 64, 256  # 4 partitions of 4 row groups


def _write(folder: str | Path, runner: dataset.PartitionRunner | None = None, resume: bool = False):
    return dataset.write_dataset(
        SPEC, folder, SOLVER, chunk_rows=CHUNK, partition_rows=PART, runner=runner, resume=resume
    )


def _bytes(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _memory_bytes(url: str) -> dict[str, bytes]:
    fs = fsspec.filesystem("memory")
    root = url.removeprefix("memory://").rstrip("/")
    return {p.rpartition("/")[2]: fs.cat_file(p) for p in sorted(fs.ls(root, detail=False))}


@pytest.fixture(scope="module")
def local(tmp_path_factory: pytest.TempPathFactory) -> dict[str, bytes]:
    folder = tmp_path_factory.mktemp("local") / "d"
    _write(folder)
    return _bytes(folder)


@pytest.fixture
def memory_url(request: pytest.FixtureRequest):
    url = f"memory://qcar-test/{request.node.name}/"
    yield url
    fs = fsspec.filesystem("memory")
    root = url.removeprefix("memory://").rstrip("/")
    if fs.exists(root):
        fs.rm(root, recursive=True)


def test_file_url_writes_the_bytes_of_a_local_dataset(local: dict[str, bytes], tmp_path: Path) -> None:
    summary = _write(f"file://{tmp_path}/d/")
    assert _bytes(tmp_path / "d") == local  # partitions and manifest, byte for byte
    assert summary.computed == summary.partitions == 4 and str(summary.path) == f"file://{tmp_path}/d/"


def test_memory_url_writes_the_bytes_of_a_local_dataset(local: dict[str, bytes], memory_url: str) -> None:
    summary = _write(memory_url)
    assert _memory_bytes(memory_url) == local
    assert summary.file_bytes == sum(len(b) for n, b in local.items() if n.startswith("part-"))


class _StopAfter:
    """A runner that computes ``n`` partitions, then is interrupted inside the next one (after
    its temporary object is open)."""

    name = "local"

    def __init__(self, n: int) -> None:
        self.n = n

    def run(self, job, indices, progress):
        for k, index in enumerate(indices):
            if k == self.n:
                with job.folder.parquet_writer(job.part_name(index), job.schema()):
                    raise KeyboardInterrupt  # as a SIGINT turns into one, mid-write
            yield dataset.compute_partition(job, index, progress)


def test_interrupted_remote_sweep_leaves_no_temp_and_resumes_to_the_same_bytes(
    local: dict[str, bytes], memory_url: str
) -> None:
    with pytest.raises(KeyboardInterrupt):
        _write(memory_url, runner=_StopAfter(2))
    left = _memory_bytes(memory_url)
    assert sorted(left) == sorted(["part-000000.parquet", "part-000001.parquet", store.MANIFEST_NAME])  # no temp
    assert sorted(remote.Folder(memory_url).read_manifest()["done"]) == ["0", "1"]
    summary = _write(memory_url, resume=True)
    assert summary.computed == 2 and _memory_bytes(memory_url) == local


def test_resume_removes_temp_objects_of_killed_writers_and_replaces_a_damaged_part(
    local: dict[str, bytes], memory_url: str
) -> None:
    _write(memory_url)
    fs = fsspec.filesystem("memory")
    root = memory_url.removeprefix("memory://").rstrip("/")
    fs.pipe_file(f"{root}/.part-000003.parquet{store.TEMP_TAG}999999-abcd.parquet", b"half a file")
    fs.pipe_file(f"{root}/part-000002.parquet", b"not parquet")  # damaged: recomputed
    fs.pipe_file(f"{root}/.DS_Store", b"the user's")  # dotfiles that are not a writer's temporary objects stay
    fs.pipe_file(f"{root}/.notes{store.TEMP_TAG}1-ab.txt", b"the user's")
    summary = _write(memory_url, resume=True)
    left = _memory_bytes(memory_url)
    assert left.pop(".DS_Store") == left.pop(f".notes{store.TEMP_TAG}1-ab.txt") == b"the user's"
    assert summary.computed == 1 and left == local


def test_refusals(memory_url: str, tmp_path: Path) -> None:
    fsspec.filesystem("memory").pipe_file(memory_url.removeprefix("memory://") + "notes.txt", b"mine")
    with pytest.raises(ParameterError, match="is not a qcar-fast dataset"):
        _write(memory_url)
    assert _memory_bytes(memory_url) == {"notes.txt": b"mine"}  # untouched
    _write(f"file://{tmp_path}/d/")
    with pytest.raises(ParameterError, match="pass --resume"):
        _write(f"file://{tmp_path}/d/")
    other = GridSpec.from_strings({"mu": "35:45:8", "k1": "16000:24000:8", "b1": "1000:1900:16"}, 3)
    with pytest.raises(ParameterError, match="not this command's grid: axes.b1"):
        dataset.write_dataset(
            other, f"file://{tmp_path}/d/", SOLVER, chunk_rows=CHUNK, partition_rows=PART, resume=True
        )


@pytest.mark.parametrize(
    ("url", "words"),
    [("nosuchprotocol://bucket/sweep/", "nosuchprotocol:// is not a store"), ("s3://bucket/sweep/", "s3fs")],
)
def test_cli_unknown_or_uninstalled_protocol_is_one_line(url: str, words: str) -> None:
    try:
        import s3fs  # noqa: F401

        if url.startswith("s3"):
            pytest.skip("s3fs is installed here")
    except ImportError:
        pass
    result = CliRunner().invoke(app, ["grid", "--n", "2", "-q", "--out", url])
    assert result.exit_code == 2
    lines = result.output.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("Error: --out") and words in lines[0], result.output


def test_cli_grid_to_a_url(tmp_path: Path) -> None:
    args = ["grid", "--mu", "35:45:4", "--k1", "16000:24000:128", "--b1", "1000:1800:256", "--t-end", "0.2", "-q"]
    url = f"file://{tmp_path}/u/"
    result = CliRunner().invoke(app, [*args, "--out", url, "--partition-rows", "65536"])
    assert result.exit_code == 0, result.output
    assert f"wrote {url}" in result.output and "2 partitions: 2 computed now" in result.output
    here = CliRunner().invoke(app, ["query", str(tmp_path / "u"), "--limit", "1", "--format", "csv"])
    assert here.exit_code == 0 and len(here.output.strip().splitlines()) == 2  # a local reader sees the same folder


class _Store(MemoryFileSystem):
    """An object store stand-in: memory underneath, but not a filesystem with folders."""

    protocol = ("qcarfakes3",)
    store: dict = {}
    pseudo_dirs = [""]

    @classmethod
    def _strip_protocol(cls, path):
        return path.removeprefix("qcarfakes3://").rstrip("/")


class _Broken(MemoryFileSystem):
    """A store whose every listing fails with the backend's own exception kind."""

    protocol = ("qcarbroken",)

    @classmethod
    def _strip_protocol(cls, path):
        return path.removeprefix("qcarbroken://").rstrip("/")

    def ls(self, path, detail=True, **kwargs):
        raise RuntimeError("NoCredentialsError: Unable to locate credentials")

    def exists(self, path, **kwargs):
        raise RuntimeError("NoCredentialsError: Unable to locate credentials")


fsspec.register_implementation("qcarfakes3", _Store, clobber=True)
fsspec.register_implementation("qcarbroken", _Broken, clobber=True)


def test_an_object_store_bucket_is_never_created() -> None:
    with pytest.raises(ParameterError, match="bucket 'nobucket' does not exist"):
        _write("qcarfakes3://nobucket/sweep/")
    assert not fsspec.filesystem("qcarfakes3").exists("nobucket")
    fsspec.filesystem("qcarfakes3").mkdir("bucket")
    summary = _write("qcarfakes3://bucket/sweep/")
    assert summary.computed == 4


def test_store_failures_are_one_line_exit_2(tmp_path: Path) -> None:
    for url, words in [
        ("qcarbroken://bucket/sweep/", "Unable to locate credentials"),
        (f"file://{tmp_path}/missing/sweep/", f"folder {tmp_path}/missing does not exist"),
    ]:
        result = CliRunner().invoke(app, ["grid", "--n", "2", "-q", "--out", url])
        assert result.exit_code == 2, result.output
        lines = result.output.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"Error: --out {url}") and words in lines[0], result.output
    assert list(tmp_path.iterdir()) == []
