"""Output files written whole or not at all, and a full disk said as such.

Every file torsim writes for the user (time series, figures, ride files, condition TOMLs) is
written to a temporary name in the same folder and renamed to its final name only once it is
complete (``os.replace``: atomic on POSIX within one filesystem). A full disk, a kill or any
other error in between leaves no file under the final name that is not complete — at most a
hidden ``.NAME.<pid>-<token>.partial.SUFFIX`` after a SIGKILL, which nothing reads.

A full disk (``ENOSPC``, ``EDQUOT``) is :class:`DiskFull`: one line naming the file, the free
space and the size of the filesystem (``shutil.disk_usage`` at the moment of the error).
"""

from __future__ import annotations

import contextlib
import errno
import os
import secrets
import shutil
from collections.abc import Iterator
from contextvars import ContextVar
from pathlib import Path

from torsim.errors import ResourceExhausted

NO_SPACE = frozenset({errno.ENOSPC, errno.EDQUOT})
# An I/O error on a filesystem with less than this free is taken for a full disk (SQLite says
# "disk I/O error" when it cannot extend its shared-memory file, pyarrow may drop the errno):
# 2 % of the filesystem, at least 64 KiB (a few SQLite pages and its 32 KiB shared memory), at
# most 1 MiB.
NEARLY_FULL_BYTES = 1 << 20
NEARLY_FULL_FRACTION = 0.02


class DiskFull(ResourceExhausted):
    """``what`` could not be written at ``path``: no space left on its filesystem."""

    def __init__(self, path: Path | str, what: str = "", stored: str = ""):
        self.path = Path(path)
        self.what = what or str(path)
        self.space = space_text(self.path)
        self.stored = stored
        tail = f"; {stored}" if stored else ""
        super().__init__(f"cannot write {self.what}: the disk is full ({self.space}){tail}")

    def stating(self, stored: str) -> DiskFull:
        """The same error, also saying what was stored before it."""
        return DiskFull(self.path, self.what, stored)


def _existing(path: Path) -> Path:
    """``path`` or its nearest existing ancestor (what ``disk_usage`` can ask about)."""
    path = Path(path).absolute()
    while not path.exists() and path != path.parent:
        path = path.parent
    return path


def free_bytes(path: Path | str) -> tuple[int, int] | None:
    """(free, total) bytes of the filesystem holding ``path``; None if it cannot be asked."""
    try:
        usage = shutil.disk_usage(_existing(Path(path)))
    except OSError:
        return None
    return usage.free, usage.total


def size_text(n: float) -> str:
    """Bytes as a short binary size: 0 B, 12 KiB, 3.4 MiB, 1.2 GiB."""
    for unit in ("B", "KiB", "MiB", "GiB"):
        if n < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit in ("B", "KiB") else f"{n:.1f} {unit}"
        n /= 1024
    raise AssertionError("unreachable")


def space_text(path: Path | str) -> str:
    """'needs more than the 12 KiB free of 300 KiB in /mnt/x' for the filesystem holding
    ``path`` (a writer that found it full: what is free once its partial file is gone)."""
    usage = free_bytes(path)
    if usage is None:
        return "free space unknown"
    free, total = usage
    where = _existing(Path(path))
    where = where if where.is_dir() else where.parent
    return f"needs more than the {size_text(free)} free of {size_text(total)} in {where}"


def nearly_full(path: Path | str) -> bool:
    """Whether the filesystem holding ``path`` has (next to) no space left."""
    usage = free_bytes(path)
    if usage is None:
        return False
    free, total = usage
    return free < max(64 * 1024, min(NEARLY_FULL_BYTES, NEARLY_FULL_FRACTION * total))


def is_no_space(exc: BaseException) -> bool:
    """An OSError for a full disk or quota (some libraries keep only the message)."""
    if not isinstance(exc, OSError):
        return False
    return exc.errno in NO_SPACE or "No space left on device" in str(exc)


@contextlib.contextmanager
def atomic_path(path: Path | str) -> Iterator[Path]:
    """A temporary path next to ``path`` for a writer; renamed to ``path`` once the block ends
    without error, removed otherwise. A full disk raises :class:`DiskFull` naming ``path``;
    other OSErrors are raised naming ``path`` rather than the temporary name.

    The temporary name keeps the suffix (matplotlib and asammdf choose the format by it).
    """
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}-{secrets.token_hex(4)}.partial{path.suffix}")
    try:
        yield tmp
        with open(tmp, "rb+") as fh:  # the contents on disk before the name points at them
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException as exc:
        # the free space as the error came, before the partial file is removed
        full = is_no_space(exc) or (isinstance(exc, OSError) and nearly_full(path.parent))
        error = DiskFull(path) if full else None
        with contextlib.suppress(OSError):
            tmp.unlink()
        if error is not None:
            raise error from None
        if isinstance(exc, OSError) and exc.errno is not None and exc.filename == str(tmp):
            raise type(exc)(exc.errno, exc.strerror, str(path)) from None
        raise


def write_text(path: Path | str, text: str) -> Path:
    """``Path.write_text`` (UTF-8), whole or not at all."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")
    return path


# ---------------------------------------------------------------- files named in input files
# the folder a relative file name in an input file is read from (an FMU file in a controller's
# block): the folder of the vehicle or campaign file being read; None = the working directory
# (--set, the API)
_PATH_BASE: ContextVar[Path | None] = ContextVar("torsim_path_base", default=None)


@contextlib.contextmanager
def files_relative_to(folder: Path | str) -> Iterator[None]:
    """Within the block, relative file names in controller parameter blocks are read from
    ``folder`` (the folder of the TOML file that gives them)."""
    token = _PATH_BASE.set(Path(folder).resolve())
    try:
        yield
    finally:
        _PATH_BASE.reset(token)


def path_base() -> Path:
    """The folder relative file names are read from now (see :func:`files_relative_to`)."""
    return _PATH_BASE.get() or Path.cwd()
