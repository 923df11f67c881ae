"""Atomic writing: single files (a temporary file beside it, then a rename) and whole output folders.

A failed run never leaves a half-written file, and an existing file is only
replaced once its successor is complete. An output folder is rebuilt beside
itself and swapped in whole (:func:`staged_folder`), so it always holds one
complete result; a file system that refuses a write (full, read-only, no
permission) is reported as one :class:`~missionplan.errors.OutputError`.
Before any work, :func:`check_writable` and :func:`check_free_space` refuse a
folder the run could not write, and :func:`folder_lock` keeps two runs from
writing into one folder.
"""

from __future__ import annotations

import errno
import json
import os
import re
import shutil
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

from missionplan.errors import OutputError

__all__ = ["write_atomic", "write_text_atomic", "write_json_atomic", "write_npz_atomic", "staged_folder",
           "foreign_files", "unkeepable_entries", "is_project_file", "clean_stale_stages", "PROJECT_FILES",
           "check_writable", "check_free_space", "folder_lock", "lock_path"]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _default_mode() -> int:
    """File mode an ordinary ``open(..., "w")`` would give (0o666 less the umask)."""
    return 0o666 & ~_umask()


def write_atomic(path: Path | str, write: Callable[[Any], None], *, binary: bool = False) -> Path:
    """Write through ``write(fileobj)`` into a temp file beside ``path``, then rename it into place."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb" if binary else "w", **({} if binary else {"encoding": "utf-8", "newline": "\n"})) as fh:
            write(fh)
            fh.flush()
            os.fsync(fh.fileno())
        os.chmod(tmp, _default_mode())  # mkstemp makes 0600 files; outputs are ordinary files
        os.replace(tmp, path)
    except BaseException as exc:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        if isinstance(exc, OSError) and exc.filename is None:
            exc.filename = str(path)      # a full disk fails in write() or fsync(), which name no file
        raise
    return path


def write_text_atomic(path: Path | str, text: str) -> Path:
    """Write ``text`` (UTF-8, LF) atomically."""
    return write_atomic(path, lambda fh: fh.write(text))


def write_json_atomic(path: Path | str, data: Any, *, indent: int | None = 1) -> Path:
    """Write ``data`` as strict JSON (NaN refused) atomically."""
    text = json.dumps(data, indent=indent, allow_nan=False, ensure_ascii=False)
    return write_text_atomic(path, text + "\n")


def write_npz_atomic(path: Path | str, **arrays: np.ndarray) -> Path:
    """Write compressed ``.npz`` arrays atomically."""
    return write_atomic(path, lambda fh: np.savez_compressed(fh, **arrays), binary=True)


# ------------------------------------------------------------------------------------------
# whole output folders: build beside, swap in


#: file names the planner writes into an output folder (anything else there is the user's)
PROJECT_FILES = re.compile(
    r"^(plan\.json|scene\.npz|check\.json|report\.html|"
    r"(convergence|cumulative_coverage|viewpoint_coverage|heatmap|ga_runs)\.png|"
    r"mission(_sortie\d+of\d+|_part\d+of\d+)?(_INCOMPLETE)?\.(plan|waypoints))$")
_STAGE_TAG = ".missionplan-stage-"


def is_project_file(name: str) -> bool:
    """Whether ``name`` is a file name the planner writes into an output folder."""
    return PROJECT_FILES.match(name) is not None


def foreign_files(folder: Path | str) -> list[str]:
    """Entries of ``folder`` the planner did not write (sorted names; empty when the folder is missing)."""
    d = Path(folder)
    if not d.is_dir():
        return []
    return sorted(p.name for p in d.iterdir() if not (p.is_file() and not p.is_symlink() and is_project_file(p.name)))


def unkeepable_entries(folder: Path | str) -> list[str]:
    """Entries of ``folder`` a staged rebuild cannot carry over untouched (sub-folders, links, devices)."""
    d = Path(folder)
    if not d.is_dir():
        return []
    return sorted(p.name for p in d.iterdir() if p.is_symlink() or not p.is_file())


def _pid_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def clean_stale_stages(folder: Path | str) -> list[Path]:
    """Remove staging folders a killed run left beside ``folder`` (their process is gone); returns them."""
    d = Path(folder)
    parent = d.parent
    removed = []
    if not parent.is_dir():
        return removed
    prefix = f".{d.name}{_STAGE_TAG}"
    for p in parent.iterdir():
        if not (p.name.startswith(prefix) and p.is_dir()):
            continue
        try:
            pid = int(p.name[len(prefix):].split("-", 1)[0])
        except ValueError:
            continue
        if pid != os.getpid() and not _pid_alive(pid):
            shutil.rmtree(p, ignore_errors=True)
            removed.append(p)
    return removed


def _exchange(a: Path, b: Path) -> bool:
    """Atomically swap two directories (Linux renameat2 RENAME_EXCHANGE); False where unsupported."""
    if not sys.platform.startswith("linux"):
        return False
    import ctypes

    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    at_fdcwd, rename_exchange = -100, 2
    res = fn(at_fdcwd, os.fsencode(str(a)), at_fdcwd, os.fsencode(str(b)), rename_exchange)
    if res != 0:
        err = ctypes.get_errno()
        if err in (errno.ENOSYS, errno.EINVAL, errno.EPERM):      # kernel or file system without it
            return False
        raise OSError(err, f"cannot swap {a} and {b}: {os.strerror(err)}")
    return True


_TMP_NAME = re.compile(r"^\.(?P<name>.+)\.[A-Za-z0-9_]{8}\.tmp$")   # write_atomic's temporary files


def _shown_name(filename: Any, folder: Path, stage: Path | None) -> str:
    """The file an OSError names, as the user knows it (``report.html``, not ``.report.html.x1y2z3q4.tmp``)."""
    if not filename:
        return ""
    p = Path(os.fsdecode(filename))
    m = _TMP_NAME.match(p.name)
    if m:
        p = p.with_name(m.group("name"))
    if stage is not None:
        try:
            return str(p.relative_to(stage))
        except ValueError:
            pass
    try:
        return str(p.relative_to(folder))
    except ValueError:
        return str(p)


def _write_failure(folder: Path, exc: OSError, stage: Path | None) -> OutputError:
    """One error for an OSError while an output folder is written (the folder is untouched by then)."""
    reason = exc.strerror or str(exc)
    name = _shown_name(exc.filename, folder, stage)
    hint = {errno.ENOSPC: "free some space or choose another --out",
            errno.EDQUOT: "free some space or choose another --out"}.get(exc.errno or 0, "choose another --out")
    kept = f"{folder} keeps its earlier result" if folder.is_dir() else f"nothing was written to {folder}"
    where = f" (writing {name})" if name else ""
    return OutputError(f"cannot write the output folder {folder}: {reason}{where}; {kept}; {hint}")


def _existing_ancestor(folder: Path) -> Path:
    p = Path(os.path.abspath(folder))
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def check_writable(folder: Path | str) -> None:
    """Refuse, before any work, an output folder that a run could not write.

    The run creates a staging folder beside ``folder`` (and the folders above
    it, when missing) and later swaps it in, so the nearest existing folder
    above must let us create a folder (probed by creating and removing one:
    a read-only file system, a missing permission, ...), and an existing
    ``folder`` must be writable itself (its old version is deleted after the
    swap).

    Raises
    ------
    OutputError
        Naming the folder that cannot be written and why.
    """
    d = Path(folder)
    anc = _existing_ancestor(d.parent)
    if not anc.is_dir():
        return                                   # an existing file on the way: check_output_folder says so
    try:
        probe = tempfile.mkdtemp(prefix=f".{d.name}{_STAGE_TAG}{os.getpid()}-probe-", dir=anc)
        os.rmdir(probe)
    except OSError as exc:
        raise OutputError(f"output folder {d}: cannot write into {anc} ({exc.strerror or exc}); "
                          f"choose another --out") from None
    if d.is_dir() and not os.access(d, os.W_OK | os.X_OK):
        raise OutputError(f"output folder {d} is not writable (its files are replaced as a whole); "
                          f"choose another --out")


def check_free_space(folder: Path | str, needed_bytes: int, what: str = "the output") -> None:
    """Refuse, before any work, when the file system of ``folder`` has less than ``needed_bytes`` free.

    Raises
    ------
    OutputError
        With the free and the needed megabytes.
    """
    d = Path(folder)
    anc = _existing_ancestor(d)
    if not anc.is_dir():
        anc = _existing_ancestor(d.parent)
    try:
        free = shutil.disk_usage(anc).free
    except OSError:
        return
    if free < needed_bytes:
        raise OutputError(f"output folder {d}: only {free / 1e6:.1f} MB free on its file system, {what} needs about "
                          f"{needed_bytes / 1e6:.1f} MB; free some space or choose another --out")


@contextmanager
def staged_folder(folder: Path | str, *, keep: Callable[[str], bool] = lambda name: False) -> Iterator[Path]:
    """Build the next version of an output folder beside it and swap it in whole at the end.

    Inside the ``with`` block the caller writes every file into the yielded
    staging folder (a hidden sibling, ``.<name>.missionplan-stage-<pid>-<n>``).
    The user's own files in the current folder (any regular file the planner
    does not write) and the planner's files for which ``keep(name)`` is true are
    carried over first as hard links (the very same files, untouched; copies
    with their times where the file system has no hard links). When
    the block ends normally the staging folder replaces the folder in one
    atomic exchange (Linux ``renameat2``; elsewhere two renames), and the old
    version is deleted. When it raises (an error, Ctrl-C, SIGTERM, ...) the
    staging folder is deleted and the folder is untouched; an ``OSError``
    (a full disk, a read-only file system, a missing permission) comes out as
    one :class:`~missionplan.errors.OutputError` that says so. A run killed
    on the way leaves only its hidden staging folder, which
    :func:`clean_stale_stages` removes on the next run. So the folder always
    holds one complete result, old or new, never a mix.

    The caller must have refused a folder holding entries that cannot be
    carried over (:func:`unkeepable_entries`: sub-folders, links).
    """
    d = Path(folder)
    try:
        d.parent.mkdir(parents=True, exist_ok=True)
        clean_stale_stages(d)
        stage = Path(tempfile.mkdtemp(prefix=f".{d.name}{_STAGE_TAG}{os.getpid()}-", dir=d.parent))
        os.chmod(stage, 0o777 & ~_umask())   # mkdtemp makes 0700 folders; an output folder is an ordinary one
    except OSError as exc:
        raise _write_failure(d, exc, None) from exc
    try:
        if d.is_dir():
            for p in d.iterdir():
                if p.is_file() and not p.is_symlink() and (not is_project_file(p.name) or keep(p.name)):
                    try:
                        os.link(p, stage / p.name)
                    except OSError:
                        shutil.copy2(p, stage / p.name)
        yield stage
        for p in stage.iterdir():
            if p.is_file():
                with open(p, "rb") as fh:
                    os.fsync(fh.fileno())
        if d.is_dir():
            if _exchange(stage, d):
                shutil.rmtree(stage, ignore_errors=True)          # now the old version
            else:
                old = Path(tempfile.mkdtemp(prefix=f".{d.name}{_STAGE_TAG}{os.getpid()}-old-", dir=d.parent))
                os.rmdir(old)
                os.rename(d, old)
                os.rename(stage, d)
                shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(stage, d)
    except BaseException as exc:
        shutil.rmtree(stage, ignore_errors=True)
        if isinstance(exc, OSError):
            raise _write_failure(d, exc, stage) from exc
        raise


# ------------------------------------------------------------------------------------------
# one run per output folder


def lock_path(folder: Path | str) -> Path:
    """The lock file of an output folder: ``.<name>.missionplan-lock`` beside it."""
    d = Path(folder)
    return d.parent / f".{d.name}{_LOCK_TAG}"


_LOCK_TAG = ".missionplan-lock"


def _holder_pid(fd: int) -> str:
    """The process id written in a lock file (empty while its holder has not written it yet)."""
    for _ in range(20):
        try:
            text = os.pread(fd, 32, 0).decode("ascii", "replace").strip()
        except OSError:
            return ""
        if text:
            return text
        time.sleep(0.01)
    return ""


@contextmanager
def folder_lock(folder: Path | str) -> Iterator[Path]:
    """Hold an exclusive lock on an output folder for a whole run; refuse at once when another run holds it.

    The lock is ``fcntl.flock`` on :func:`lock_path` (a hidden file beside the
    folder, holding the holder's process id). The kernel releases it when the
    process ends, however it ends, so a killed run never blocks the next one;
    the file is removed when the block ends (while still locked, and a run
    that locked a file removed under it tries again, so two runs never both
    hold it). Folders above ``folder`` that are missing are created for the lock
    file and removed again at the end when they are still empty.

    Yields the lock file's path. Where ``fcntl`` is missing (Windows) nothing is locked.

    Raises
    ------
    OutputError
        Another process holds the lock (the message names its process id), or the lock file cannot be created.
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield lock_path(folder)
        return
    d = Path(folder)
    lock = lock_path(d)
    created = []
    p = Path(os.path.abspath(d.parent))
    while not p.exists() and p != p.parent:
        created.append(p)
        p = p.parent
    try:
        d.parent.mkdir(parents=True, exist_ok=True)
        while True:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT | getattr(os, "O_CLOEXEC", 0), 0o666 & ~_umask() | 0o600)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                pid = _holder_pid(fd)
                try:
                    gone = os.stat(lock).st_ino != os.fstat(fd).st_ino
                except FileNotFoundError:
                    gone = True
                os.close(fd)
                if gone:                          # its holder ended and removed it just now: again
                    continue
                raise OutputError(f"output folder {d} is in use by another missionplan run "
                                  f"(process {pid or 'id not known yet'}, lock file {lock}); wait for it to end "
                                  f"or choose another --out") from None
            except BaseException:
                os.close(fd)
                raise
            try:
                same = os.stat(lock).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)                          # its previous holder removed it after we opened it: again
    except OSError as exc:
        raise OutputError(f"output folder {d}: cannot create its lock file {lock} ({exc.strerror or exc}); "
                          f"choose another --out") from None
    try:
        os.ftruncate(fd, 0)
        os.pwrite(fd, f"{os.getpid()}\n".encode("ascii"), 0)
        yield lock
    finally:
        try:
            os.unlink(lock)
        except OSError:
            pass
        os.close(fd)
        for q in created:                         # innermost first
            try:
                q.rmdir()
            except OSError:
                break
