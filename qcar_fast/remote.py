"""Dataset folders behind an fsspec URL (``s3://bucket/sweep/``, ``gs://``, ``abfs://``, ...):
the few file operations ``dataset.py`` needs, done through the filesystem package the user
installed (s3fs, gcsfs, adlfs ...; none is a dependency of qcar-fast).

What it is for: ``grid --out s3://bucket/sweep/ --dask tcp://...`` writes each partition from
the worker that computed it straight to the store, and the client writes the manifest there
too, so no shared filesystem is needed.  Publishing keeps the local rules: a partition is
streamed to a temporary object beside its final name (``.part-000012.parquet.partial-<pid>-
<token>.parquet``) and moved onto the final name only after its footer is written, so a reader
never sees a half-written partition (on object stores the move is a copy of the finished object,
then a delete); the manifest is replaced the same way, after the partition it names.  The bytes
of a partition are those of a local dataset's (same writer, same options).

What it is not: a reader.  The reading commands (query, sensitivity, plot, report, explore)
take local paths; read a remote dataset where it is mounted, or copy it (``aws s3 sync``).
No free-space check is possible before the run (object stores have no such figure).
"""

from __future__ import annotations

import json
import os
import re
import secrets
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pyarrow as pa
import pyarrow.parquet as pq

from qcar_fast import store
from qcar_fast.model import PARAMETERS, ParameterError

URL = re.compile(r"^([a-zA-Z][a-zA-Z0-9+.-]*)://")  # scheme://... (a Windows drive letter has no //)


def is_url(text: str | os.PathLike[str]) -> bool:
    """Whether ``text`` is a URL (``scheme://...``) rather than a local path."""
    return isinstance(text, str) and URL.match(text) is not None


def folder_url(url: str) -> str:
    """``url`` as a folder URL: one trailing slash."""
    return url.rstrip("/") + "/"


# fsspec protocols that are a store a dataset can be written to (folders or object keys); the
# others fsspec knows (dir://, zip://, reference://, http://, cache layers, ...) need arguments a URL
# cannot carry or cannot hold a dataset, and fail inside fsspec with its own words
STORES = (
    "file", "local", "memory", "s3", "s3a", "gs", "gcs", "abfs", "abfss", "az", "adl", "oci", "oss",
    "hdfs", "webhdfs", "sftp", "ssh", "r2",
)  # fmt: skip


def _registered_store(scheme: str) -> bool:
    """A protocol registered at run time by a program (``fsspec.register_implementation``), not
    one of fsspec's own built-in filesystems: the program vouches for it."""
    try:
        from fsspec.registry import known_implementations, registry
    except ImportError:
        return False
    return scheme in registry and scheme not in known_implementations


def filesystem(url: str) -> tuple[Any, str]:
    """The fsspec filesystem of ``url`` and the path inside it; one line naming the package
    to install when fsspec or the protocol's package is missing, and one naming the stores
    accepted (``STORES``) for any other scheme."""
    scheme = URL.match(url).group(1).lower()  # type: ignore[union-attr]
    if scheme not in STORES and not _registered_store(scheme):
        raise ParameterError(
            f"--out {url}: {scheme}:// is not a store qcar-fast writes datasets to; give a folder (--out DIR/) or "
            "a URL of one of " + ", ".join(f"{s}://" for s in STORES if s != "local")
        )
    try:
        import fsspec
    except ImportError:
        raise ParameterError(
            f"--out {url}: writing to {scheme}:// needs fsspec and its {scheme} filesystem package "
            "(e.g. pip install s3fs for s3://)"
        ) from None
    try:
        fs, path = fsspec.core.url_to_fs(url)
    except ImportError as err:  # fsspec knows the protocol, its package is not installed
        raise ParameterError(f"--out {url}: {str(err).splitlines()[0]}") from None
    except ValueError as err:  # unknown protocol
        raise ParameterError(f"--out {url}: {err}") from None
    except Exception as err:  # noqa: BLE001 - a store's package refusing the URL (no bucket, bad host, ...)
        words = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ParameterError(f"--out {url}: {scheme}:// cannot open this URL: {words[:200]}") from None
    return fs, path.rstrip("/")


def _temp_name(path: str) -> str:
    folder, _, name = path.rpartition("/")
    suffix = os.path.splitext(name)[1]
    return f"{folder}/.{name}{store.TEMP_TAG}{os.getpid()}-{secrets.token_hex(4)}{suffix}"


def _put_atomic(fs: Any, path: str, write: Callable[[Any], None]) -> None:
    """Write ``path`` through a temporary object: ``write(handle)`` fills it, then it is moved
    onto ``path``; on any exception (KeyboardInterrupt included) the temporary object is removed."""
    tmp = _temp_name(path)
    try:
        with fs.open(tmp, "wb") as handle:
            write(handle)
        fs.mv(tmp, path)
    except BaseException:
        try:
            if fs.exists(tmp):
                fs.rm(tmp)
        except Exception:  # noqa: BLE001 - best effort; the original error is what the user must see
            pass
        raise


class Folder:
    """A dataset folder at an fsspec URL.  Picklable (the URL only), so a Dask task can carry
    it; the filesystem object is made again in each process."""

    def __init__(self, url: str) -> None:
        self.url = folder_url(url)
        self._fs: Any = None
        self._path = ""

    def __getstate__(self) -> dict[str, Any]:
        return {"url": self.url}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__init__(state["url"])  # type: ignore[misc]

    def __str__(self) -> str:
        return self.url

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Folder) and other.url == self.url

    def __hash__(self) -> int:
        return hash(self.url)

    @property
    def fs(self) -> Any:
        if self._fs is None:
            self._fs, self._path = filesystem(self.url)
        return self._fs

    def path(self, name: str) -> str:
        """The filesystem path of ``name`` inside the folder."""
        self.fs  # noqa: B018 - resolves _path
        return f"{self._path}/{name}"

    def local_path(self) -> Path | None:
        """The folder as a local path when the URL is ``file://`` (its disk can be checked), else None."""
        protocols = {self.fs.protocol} if isinstance(self.fs.protocol, str) else set(self.fs.protocol)
        return Path(self.path("").rstrip("/")) if protocols & {"file", "local"} else None

    @property
    def in_memory(self) -> bool:
        """The folder is in this process's memory (``memory://``): it ends with the process, so
        nothing of it can be resumed, and its size is bounded by the memory, not a disk."""
        protocols = {self.fs.protocol} if isinstance(self.fs.protocol, str) else set(self.fs.protocol)
        return "memory" in protocols

    def exists(self, name: str) -> bool:
        return bool(self.fs.exists(self.path(name)))

    def names(self) -> list[str]:
        """Names of the entries in the folder; [] when it does not exist."""
        try:
            entries = self.fs.ls(self.path("").rstrip("/"), detail=False)
        except FileNotFoundError:
            return []
        return [e.rstrip("/").rpartition("/")[2] for e in entries]

    def make(self) -> None:
        """Create the folder: on a filesystem with folders (file://, memory://) below an existing
        parent, as a local folder is; on an object store nothing is created (keys need no folders)
        but its bucket must exist: a mistyped bucket name never becomes a new bucket."""
        path = self.path("").rstrip("/")
        protocols = {self.fs.protocol} if isinstance(self.fs.protocol, str) else set(self.fs.protocol)
        if protocols & {"file", "local", "memory"}:
            parent = path.rpartition("/")[0]
            if "memory" not in protocols and parent and not self.fs.isdir(parent):
                raise ParameterError(f"--out {self.url}: folder {parent} does not exist")
            self.fs.makedirs(path, exist_ok=True)
            return
        bucket = path.split("/", 1)[0]
        if not self.fs.exists(bucket):
            raise ParameterError(f"--out {self.url}: bucket {bucket!r} does not exist (qcar-fast creates no buckets)")

    def read_manifest(self) -> dict[str, Any] | None:
        """The folder's manifest, checked as a local one is; None when there is none."""
        name = store.MANIFEST_NAME
        if not self.exists(name):
            return None
        try:
            text = self.fs.cat_file(self.path(name)).decode("utf-8")
        except (OSError, UnicodeDecodeError) as err:
            raise ParameterError(f"{self.url}: cannot read {name}: {err}") from None
        return store.parse_manifest(text, self.url)

    def write_manifest(self, manifest: dict[str, Any]) -> None:
        data = (json.dumps(manifest, sort_keys=True, indent=1) + "\n").encode("utf-8")
        _put_atomic(self.fs, self.path(store.MANIFEST_NAME), lambda handle: handle.write(data))

    def size(self, name: str) -> int:
        return int(self.fs.size(self.path(name)))

    def open(self, name: str) -> Any:
        """``name`` opened for reading, as a binary file object (a context manager)."""
        return self.fs.open(self.path(name), "rb")

    @contextmanager
    def parquet_writer(
        self, name: str, table_schema: pa.Schema, compression: str = "snappy"
    ) -> Iterator[Callable[[pa.Table], None]]:
        """As ``store.parquet_writer`` (same writer options, so the same bytes), to a temporary
        object moved onto ``name`` after the footer is written; replaces ``name`` if it exists
        (the caller verified it first)."""
        params = [n for n in table_schema.names if n in PARAMETERS]
        tmp = _temp_name(self.path(name))
        handle = self.fs.open(tmp, "wb")
        try:
            writer = pq.ParquetWriter(handle, table_schema, compression=compression, use_dictionary=params)
            try:
                yield lambda table: writer.write_table(table, row_group_size=max(table.num_rows, 1))
            finally:
                writer.close()
            handle.close()
            self.fs.mv(tmp, self.path(name))
        except BaseException:
            try:
                handle.close()
                if self.fs.exists(tmp):
                    self.fs.rm(tmp)
            except Exception:  # noqa: BLE001 - best effort; the original error is what the user must see
                pass
            raise

    def remove_temps(self) -> list[str]:
        """Temporary objects left by killed writers (resume only: no writer of this dataset runs
        then; a PID on another host cannot be checked, so every one is removed)."""
        gone = [n for n in self.names() if store.dataset_temp_pid(n) is not None]
        for name in gone:
            self.fs.rm(self.path(name))
        return gone
