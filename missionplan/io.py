"""Atomic file writing: a temporary file in the same folder, then a rename.

A failed run never leaves a half-written file, and an existing file is only
replaced once its successor is complete.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any, Callable

import numpy as np

__all__ = ["write_atomic", "write_text_atomic", "write_json_atomic", "write_npz_atomic"]


def _default_mode() -> int:
    """File mode an ordinary ``open(..., "w")`` would give (0o666 less the umask)."""
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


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
