"""Array helpers shared by every stage."""

from __future__ import annotations

import numpy as np

__all__ = ["readonly"]


def readonly(a: np.ndarray) -> np.ndarray:
    """Return ``a`` as a C-contiguous array flagged read-only (trimesh habit)."""
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a
