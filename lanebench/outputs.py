"""The one way lanebench writes an output file: atomically, never through a link, nothing half-written.

Every file a command writes (indexes, prediction files, ``--json`` / ``--csv`` / ``--per-frame`` reports, cache
shards and manifests, checkpoints, pictures) goes through :func:`open_output` (or its shorthands
:func:`write_text` / :func:`write_bytes`):

1. the data go to a new temporary file *in the destination folder* (created with ``O_EXCL``, so it cannot be an
   existing file or link), which is flushed and ``fsync``-ed;
2. :func:`os.replace` renames it over the final name.  A rename replaces a symbolic link at that name by the new
   file; it never writes into the link's target;
3. on any failure the temporary file is removed and the destination is left as it was, and an ``OSError`` is
   re-raised as :class:`OutputError` naming the *final* file and the cause in words ("disk full (no space left
   on device)", ...), which the CLI prints as one line.

Paths inside an output folder that come from input data (image names in a list file, ...) are joined with
:func:`safe_join`, which refuses absolute and ``..`` components, and folders are made with :func:`make_dirs`,
which refuses to descend through a symbolic link below the output root.

Standard library only (imported by the converters and the command modules).
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path, PurePosixPath, PureWindowsPath
from typing import IO, Any

__all__ = ["TMP_SUFFIX", "OutputError", "describe_os_error", "make_dirs", "open_output", "safe_join",
           "write_bytes", "write_text"]

#: Temporary output files are named ``.<final name>.<random>.tmp`` in the destination folder.
TMP_SUFFIX = ".tmp"

_CAUSES = {
    errno.ENOSPC: "disk full (no space left on device)",
    errno.EDQUOT: "disk quota exceeded",
    errno.EROFS: "read-only file system",
    errno.EACCES: "permission denied",
    errno.EPERM: "operation not permitted",
    errno.ENAMETOOLONG: "file name too long",
    errno.ELOOP: "too many levels of symbolic links",
    errno.EISDIR: "is a directory",
    errno.ENOTDIR: "a component of the path is not a directory",
    errno.ENOENT: "no such file or directory",
    errno.EFBIG: "file too large",
    errno.EMFILE: "too many open files",
    errno.EIO: "input/output error",
}


def describe_os_error(exc: OSError) -> str:
    """The cause of an ``OSError`` in words, e.g. ``'disk full (no space left on device)'`` for ``ENOSPC``.

    >>> describe_os_error(OSError(errno.ENOSPC, "No space left on device"))
    'disk full (no space left on device)'
    >>> describe_os_error(OSError("something odd"))
    'something odd'
    """
    if exc.errno in _CAUSES:
        return _CAUSES[exc.errno]
    return exc.strerror or str(exc) or type(exc).__name__


class OutputError(OSError):
    """An output file could not be written: ``str()`` is ``'<file>: cannot write: <cause>'``.

    >>> str(OutputError("out/res.csv", "disk full (no space left on device)", errno.ENOSPC))
    'out/res.csv: cannot write: disk full (no space left on device)'
    """

    def __init__(self, path: str | os.PathLike[str], reason: str, err: int | None = None) -> None:
        super().__init__(err if err is not None else errno.EIO, reason, os.fspath(path))
        self.path = os.fspath(path)
        self.reason = reason

    def __str__(self) -> str:
        return f"{self.path}: cannot write: {self.reason}"

    def __reduce__(self):  # keep the fields across process boundaries (joblib workers)
        return (type(self), (self.path, self.reason, self.errno))


def _as_output_error(path: Path, exc: OSError) -> OutputError:
    if isinstance(exc, OutputError):
        return exc
    return OutputError(path, describe_os_error(exc), exc.errno)


@contextlib.contextmanager
def open_output(path: str | os.PathLike[str], mode: str = "w", *, encoding: str | None = "utf-8",
                newline: str | None = None, fsync: bool = True) -> Iterator[IO[Any]]:
    """Open ``path`` for writing through a temporary file; on a clean exit rename it into place.

    ``mode`` is ``"w"`` (text; ``encoding`` and ``newline`` as :func:`open`) or ``"wb"``.  The parent folder must
    exist.  If the ``with`` body raises, or flushing, ``fsync`` or the rename fails, the temporary file is removed,
    ``path`` keeps its old content (or stays absent), and an ``OSError`` leaves as :class:`OutputError` naming
    ``path``.  A symbolic link at ``path`` is replaced by the file, its target is left alone.

    >>> import tempfile, pathlib
    >>> d = pathlib.Path(tempfile.mkdtemp())
    >>> with open_output(d / "a.txt") as fh:
    ...     _ = fh.write("hello\\n")
    >>> (d / "a.txt").read_text(), sorted(p.name for p in d.iterdir())
    ('hello\\n', ['a.txt'])
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb', not {mode!r}")
    final = Path(path)
    folder = final.parent
    try:
        fd, tmp_name = tempfile.mkstemp(prefix=f".{final.name}.", suffix=TMP_SUFFIX, dir=folder)
    except OSError as exc:
        raise _as_output_error(final, exc) from exc
    tmp = Path(tmp_name)
    try:
        if mode == "wb":
            fh: IO[Any] = os.fdopen(fd, "wb")
        else:
            fh = os.fdopen(fd, "w", encoding=encoding, newline=newline)
        with fh:
            yield fh
            fh.flush()
            if fsync:
                os.fsync(fh.fileno())
        os.chmod(tmp, _mode_for(final))  # mkstemp makes 0600
        os.replace(tmp, final)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        if isinstance(exc, OSError):
            raise _as_output_error(final, exc) from exc
        raise


def _mode_for(final: Path) -> int:
    # A file that is replaced keeps its permission bits; a new one (or one replacing a link) gets rw-r--r--.
    try:
        st = os.lstat(final)
    except OSError:
        return 0o644
    import stat

    return stat.S_IMODE(st.st_mode) if stat.S_ISREG(st.st_mode) else 0o644


def write_text(path: str | os.PathLike[str], text: str, *, encoding: str = "utf-8", newline: str | None = "\n",
               fsync: bool = True) -> None:
    """Write ``text`` to ``path`` atomically (:func:`open_output`); ``newline="\\n"`` writes ``\\n`` as is."""
    with open_output(path, "w", encoding=encoding, newline=newline, fsync=fsync) as fh:
        fh.write(text)


def write_bytes(path: str | os.PathLike[str], data: bytes, *, fsync: bool = True) -> None:
    """Write ``data`` to ``path`` atomically (:func:`open_output`)."""
    with open_output(path, "wb", fsync=fsync) as fh:
        fh.write(data)


def safe_join(root: str | os.PathLike[str], relative: str, *, source: str | None = None,
              line: int | None = None) -> Path:
    """``root / relative`` for a ``relative`` path taken from input data; refuse one that would leave ``root``.

    An absolute path, a drive, or a ``..`` component raises :class:`~lanebench.errors.LaneFormatError` (naming
    ``source`` and ``line`` when given, else ``relative``).  ``.`` and empty components are dropped.

    >>> safe_join("out", "driver_1/a.lines.txt").as_posix()
    'out/driver_1/a.lines.txt'
    >>> safe_join("out", "a/../../evil.txt", source="list.txt", line=3)
    Traceback (most recent call last):
    ...
    lanebench.errors.LaneFormatError: list.txt:3: path 'a/../../evil.txt' leaves the output folder (a '..' component)
    """
    from lanebench.errors import LaneFormatError

    where = source if source is not None else relative
    if "\x00" in relative:
        raise LaneFormatError(where, line, f"path {relative!r} contains a NUL byte")
    if PurePosixPath(relative).is_absolute() or PureWindowsPath(relative).drive or relative.startswith("\\"):
        raise LaneFormatError(where, line, f"path {relative!r} is absolute: it must be relative to the output folder")
    parts = [p for p in relative.replace("\\", "/").split("/") if p not in ("", ".")]
    if ".." in parts:
        raise LaneFormatError(where, line, f"path {relative!r} leaves the output folder (a '..' component)")
    if not parts:
        raise LaneFormatError(where, line, f"path {relative!r} names no file")
    return Path(root).joinpath(*parts)


def make_dirs(root: str | os.PathLike[str], folder: str | os.PathLike[str]) -> Path:
    """Create ``folder`` (``root`` or a folder below it) and its parents; never descend through a link below ``root``.

    ``root`` itself may be a link (the user named it); any existing component between ``root`` and ``folder``
    that is a symbolic link raises :class:`OutputError`, so nothing is written outside ``root`` through a link
    planted inside it.
    """
    root_p = Path(root)
    target = Path(folder)
    try:
        rel = target.relative_to(root_p)
    except ValueError:
        raise ValueError(f"{target} is not inside {root_p}") from None
    try:
        root_p.mkdir(parents=True, exist_ok=True)
        here = root_p
        for part in rel.parts:
            here = here / part
            if here.is_symlink():
                raise OutputError(here, "is a symbolic link: lanebench does not write through links", errno.ELOOP)
            try:
                here.mkdir()
            except FileExistsError:
                if not here.is_dir():
                    raise OutputError(here, "exists and is not a folder", errno.ENOTDIR) from None
    except OutputError:
        raise
    except OSError as exc:
        raise _as_output_error(Path(exc.filename) if exc.filename else target, exc) from exc
    return target
