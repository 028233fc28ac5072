"""All-or-nothing output files: every stage writes through :func:`atomic_write`.

A reader (a user, Snakemake, the next stage) sees either the old version of a stage's outputs or
the whole new one, never a mixture, and a write that fails (disk full, read-only folder, ``--out``
naming a file) leaves nothing behind and becomes one :class:`~icrcage.errors.UserError` line::

    from icrcage.outputs import atomic_write, output_set

    atomic_write("results/x.json", text)        # alone: a temporary file, then os.replace

    with output_set():                           # several files: one set
        atomic_write(out / "element_q.npz", a)   # staged as a hidden temporary file beside it
        atomic_write(out / "summary.json", b)    # the last file staged is the set's marker

Inside :func:`output_set` every :func:`atomic_write` (also from helpers such as
:func:`icrcage.plotting.save_png`) only stages its file. When the block ends without an error
the set is put in place: the marker's old version is removed first, the other files replace
theirs, the marker comes last; so a set whose marker exists is complete. When the block raises,
the staged files are removed (and the folders the set created, if left empty), and the old
files stay as they were. Renames within a folder do not need disk space, so a full disk
stops the set while it is being staged, before anything is replaced.
"""

from __future__ import annotations

import contextlib
import contextvars
import errno
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from icrcage.errors import UserError

__all__ = ["atomic_write", "output_set", "OutputSet", "check_folder", "write_error"]

_ACTIVE: contextvars.ContextVar[OutputSet | None] = contextvars.ContextVar(
    "icrcage_output_set", default=None)


def write_error(path: str | os.PathLike, exc: OSError) -> UserError:
    """One line for a failed write: ``<path>: cannot write (<reason>)``."""
    reason = (exc.strerror or os.strerror(exc.errno)) if exc.errno else str(exc)
    if exc.errno == errno.ENOSPC:
        reason = "no space left on device"
    elif exc.errno == errno.EROFS:
        reason = "read-only file system"
    elif exc.errno in (errno.EACCES, errno.EPERM):
        reason = "permission denied (a read-only folder?)"
    return UserError(f"{path}: cannot write ({reason})")


def check_folder(folder: str | os.PathLike) -> None:
    """Raise ``UserError`` when ``folder`` (or a folder above it) exists but is not a folder:
    an output folder named like an existing file, checked before the work that fills it."""
    for p in (Path(folder), *Path(folder).parents):
        if p.is_dir():
            return
        if p.exists() or p.is_symlink():
            raise UserError(f"{p}: exists and is not a folder")


def _write_all(fd: int, data: bytes) -> None:
    """Write every byte of ``data`` to the open file ``fd`` (tests inject faults here)."""
    view = memoryview(data)
    while view:
        view = view[os.write(fd, view):]


def _file_mode() -> int:
    """The mode ``open()`` gives a new file: 0666 less the umask (mkstemp makes it 0600)."""
    umask = os.umask(0)
    os.umask(umask)
    return 0o666 & ~umask


class OutputSet:
    """Files staged beside their targets, put in place together by :meth:`commit`."""

    def __init__(self) -> None:
        self._staged: dict[Path, Path] = {}  # target -> temporary file, in staging order
        self._created: list[Path] = []       # folders this set made, outermost first

    def _folder(self, folder: Path) -> None:
        """Make ``folder`` (and its parents); a path on the way that is a file is an error."""
        check_folder(folder)
        missing = []
        for p in (folder, *folder.parents):
            if p.is_dir():
                break
            missing.append(p)
        for p in reversed(missing):
            try:
                p.mkdir()
            except FileExistsError:
                if not p.is_dir():
                    raise UserError(f"{p}: exists and is not a folder") from None
                continue
            except OSError as exc:
                raise write_error(p, exc) from None
            self._created.append(p)

    def add(self, path: str | os.PathLike, data: bytes | str) -> Path:
        """Stage ``data`` for ``path`` (a temporary file in its folder); returns the target."""
        path = Path(path)
        if path.is_dir():
            raise UserError(f"{path}: is a folder, not a file")
        self._folder(path.parent)
        if isinstance(data, str):
            data = data.encode("utf-8")
        try:
            fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
        except OSError as exc:
            raise write_error(path, exc) from None
        try:
            os.chmod(tmp, _file_mode())
            _write_all(fd, data)
        except OSError as exc:
            os.close(fd)
            Path(tmp).unlink(missing_ok=True)
            raise write_error(path, exc) from None
        os.close(fd)
        old = self._staged.pop(path, None)
        if old is not None:  # the same file written twice: the last version counts
            old.unlink(missing_ok=True)
        self._staged[path] = Path(tmp)
        return path

    def commit(self) -> list[Path]:
        """Put every staged file in place, the marker (the last staged) last; returns targets."""
        targets = list(self._staged)
        if not targets:
            return []
        marker = target = targets[-1]
        try:
            marker.unlink(missing_ok=True)
            for target in targets:
                os.replace(self._staged[target], target)
                del self._staged[target]
        except OSError as exc:
            self.abort()
            raise write_error(target, exc) from None
        self._created.clear()
        return targets

    def abort(self) -> None:
        """Remove the staged files and the folders this set created that are left empty."""
        for tmp in self._staged.values():
            with contextlib.suppress(OSError):
                tmp.unlink()
        self._staged.clear()
        for folder in reversed(self._created):
            with contextlib.suppress(OSError):
                folder.rmdir()
        self._created.clear()


@contextlib.contextmanager
def output_set() -> Iterator[OutputSet]:
    """Collect every :func:`atomic_write` of the block into one all-or-nothing set.

    Nested blocks join the outermost set. On an exception the staged files are removed and the
    exception propagates (an ``OSError`` of a write has already become a ``UserError``).
    """
    active = _ACTIVE.get()
    if active is not None:
        yield active
        return
    staged = OutputSet()
    token = _ACTIVE.set(staged)
    try:
        yield staged
    except BaseException:
        _ACTIVE.reset(token)
        staged.abort()
        raise
    _ACTIVE.reset(token)
    staged.commit()


def atomic_write(path: str | os.PathLike, data: bytes | str) -> None:
    """Write ``data`` to ``path`` so readers see the old file or the whole new one, never part.

    Inside :func:`output_set` the file joins that set; alone it is a set of one. The folder is
    created when needed. A failed write raises ``UserError("<path>: cannot write (<reason>)")``
    and leaves no temporary file.
    """
    active = _ACTIVE.get()
    if active is not None:
        active.add(path, data)
        return
    with output_set() as single:
        single.add(path, data)
