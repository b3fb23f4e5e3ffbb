"""Atomic file output: an interrupt never leaves a half-written file or a mixed set of results.

Every file hcbf-qp writes goes through this module. A single file is written to a temporary
file in the same folder, flushed and ``fsync``-ed, then renamed over the target with
:func:`os.replace` (atomic on POSIX and on Windows within one volume), so a reader sees either
the old file or the new one, never a part. A *set* of outputs (a run's metrics, tables and
figures) is written into a fresh staging folder beside the target and swapped in as a whole by
:class:`OutputSet`, so an interrupted run leaves the previous run's set intact and no new file
beside stale ones.

Functions
---------
:func:`check_writable_dir`
    Fail at once, before any work, if a folder cannot be created or written.
:func:`write_bytes`, :func:`write_text`, :func:`write_json`
    One file, atomically.
:func:`atomic_path`
    A temporary path for libraries that insist on writing to a file name themselves
    (``matplotlib``'s ``savefig``, ``pyarrow.parquet.write_table``); renamed on success.
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from .errors import InvalidInputError

__all__ = [
    "OutputSet",
    "atomic_path",
    "check_writable_dir",
    "check_writable_file",
    "write_bytes",
    "write_json",
    "write_text",
]


def _fsync_dir(folder: Path) -> None:
    """Make a rename durable (POSIX); a no-op where folders cannot be opened."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def check_writable_dir(path: str | os.PathLike[str], *, what: str = "out") -> Path:
    """Check that ``path`` is, or can be made, a writable folder; create it.

    Raises :class:`~hcbf_qp.errors.InvalidInputError` (its ``argument`` is ``what``, the
    option's name as the user typed it) naming the path and the reason when it names an
    existing file, sits under a file, or cannot be created or written. Call it before any long
    computation whose results go there.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise InvalidInputError(what, str(p), "a folder (or a path to create one)", "it is a file")
    for parent in p.parents:
        if parent.exists():
            if not parent.is_dir():
                detail = f"{str(parent)!r} is a file, not a folder"
                raise InvalidInputError(what, str(p), "a path under a folder", detail)
            break
    try:
        p.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(prefix=".hcbf-probe-", dir=p)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        detail = f"not writable: {exc.strerror or exc}"
        raise InvalidInputError(what, str(p), "a writable folder", detail) from exc
    return p


def check_writable_file(path: str | os.PathLike[str], *, what: str = "path") -> Path:
    """Check that a file can be written at ``path`` (its folder exists or can be made, it is no folder)."""
    p = Path(path)
    if p.is_dir():
        raise InvalidInputError(what, str(p), "a file name", "it is a folder")
    check_writable_dir(p.parent if str(p.parent) else Path("."), what=f"folder of {what}")
    if p.exists() and not os.access(p, os.W_OK):
        raise InvalidInputError(what, str(p), "a writable file", "not writable")
    return p


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success it is renamed over ``path``.

    On any exception (``KeyboardInterrupt`` included) the temporary file is removed and the
    target keeps its old content. The temporary name keeps ``path``'s suffix, so a writer that
    picks its format from the extension still does.
    """
    target = Path(path)
    folder = target.parent if str(target.parent) else Path(".")
    fd, tmp_name = tempfile.mkstemp(prefix=f".{target.name}.", suffix=f".tmp{target.suffix}", dir=folder)
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, target)
        _fsync_dir(folder)
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise


def write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; return the path."""
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return Path(path)


def write_text(path: str | os.PathLike[str], text: str, *, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically (UTF-8 by default); return the path."""
    return write_bytes(path, text.encode(encoding))


def write_json(
    path: str | os.PathLike[str], doc: Any, *, indent: int | None = 1, sort_keys: bool = False
) -> Path:
    """Write ``doc`` as strict JSON (no NaN or infinity) atomically, with a final newline.

    Raises :class:`ValueError` before touching the file if ``doc`` holds a non-finite float.
    """
    text = json.dumps(doc, indent=indent, sort_keys=sort_keys, allow_nan=False) + "\n"
    return write_text(path, text)


class OutputSet:
    r"""Write a run's outputs as one set: all of them appear together, or none do.

    Files are written into a staging folder beside ``folder`` (same file system); :meth:`commit`
    moves each into ``folder`` with an atomic rename, after removing there the files an earlier
    run wrote under the names this set declares stale (``replaces``), so no new file stands
    beside stale ones of an earlier run. Used as a context manager it commits on success and
    discards the staging folder on any exception, leaving ``folder`` as it was.

    Parameters
    ----------
    folder
        The output folder (created, and checked writable, at once).
    replaces
        File names (relative to ``folder``) that belong to this kind of run: any of them that
        this set does not write is removed at commit, so a run without figures does not leave
        an earlier run's figures beside its new metrics.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> with OutputSet(d) as out:
    ...     _ = write_text(out.path("table.txt"), "A 0.1\\n")
    >>> (d / "table.txt").read_text()
    'A 0.1\\n'
    """

    def __init__(self, folder: str | os.PathLike[str], *, replaces: tuple[str, ...] = ()) -> None:
        self.folder = check_writable_dir(folder)
        self.replaces = tuple(replaces)
        self._stage = Path(tempfile.mkdtemp(prefix=".hcbf-staging-", dir=self.folder))
        self._done = False

    def path(self, name: str) -> Path:
        """The staging path for output file ``name`` (a relative path inside the set)."""
        if self._done:
            raise RuntimeError("this OutputSet has already been committed or discarded")
        rel = Path(name)
        if rel.is_absolute() or ".." in rel.parts:
            raise InvalidInputError("name", name, "a relative path inside the output folder")
        p = self._stage / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        return p

    def commit(self) -> list[Path]:
        """Move every staged file into the folder; return the final paths (sorted)."""
        staged = sorted(p for p in self._stage.rglob("*") if p.is_file())
        written = {p.relative_to(self._stage) for p in staged}
        for name in self.replaces:
            old = self.folder / name
            if Path(name) not in written and old.is_file():
                old.unlink()
        out = []
        for p in staged:
            rel = p.relative_to(self._stage)
            dest = self.folder / rel
            dest.parent.mkdir(parents=True, exist_ok=True)
            os.replace(p, dest)
            out.append(dest)
        _fsync_dir(self.folder)
        self.discard()
        return out

    def discard(self) -> None:
        """Remove the staging folder and whatever is in it."""
        self._done = True
        shutil.rmtree(self._stage, ignore_errors=True)

    def __enter__(self) -> OutputSet:
        return self

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.discard()
