"""Atomic writing: single files (a temporary file beside it, then a rename) and whole output folders.

A failed run never leaves a half-written file, and an existing file is only
replaced once its successor is complete. An output folder is rebuilt beside
itself and swapped in whole (:func:`staged_folder`), so it always holds one
complete result.
"""

from __future__ import annotations

import errno
import json
import os
import re
import shutil
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Iterator

import numpy as np

__all__ = ["write_atomic", "write_text_atomic", "write_json_atomic", "write_npz_atomic", "staged_folder",
           "foreign_files", "unkeepable_entries", "is_project_file", "clean_stale_stages", "PROJECT_FILES"]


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
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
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
    version is deleted. When it raises (an error, Ctrl-C, ...) the staging
    folder is deleted and the folder is untouched. A run killed on the way
    leaves only its hidden staging folder, which :func:`clean_stale_stages`
    removes on the next run. So the folder always holds one complete result,
    old or new, never a mix.

    The caller must have refused a folder holding entries that cannot be
    carried over (:func:`unkeepable_entries`: sub-folders, links).
    """
    d = Path(folder)
    d.parent.mkdir(parents=True, exist_ok=True)
    clean_stale_stages(d)
    stage = Path(tempfile.mkdtemp(prefix=f".{d.name}{_STAGE_TAG}{os.getpid()}-", dir=d.parent))
    os.chmod(stage, 0o777 & ~_umask())   # mkdtemp makes 0700 folders; an output folder is an ordinary one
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
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
