"""numba kernel of the camera's field-of-view test, for the greedy poses' single-row recomputations.

:func:`view_matrix` computes exactly what
:func:`missionplan.visibility.camera._view_matrix` computes with NumPy, the
same floating-point operations in the same order (``tests/missionplan/kernels/
test_kernels_poses.py`` compares them bit for bit), without NumPy's per-call
overhead: the greedy poses recompute one candidate's view row at a time once
their view cache is full (2.1 M rows of about 200 microseconds each on beamslab
at a 10 m visible distance). Block computations (many rows at once) stay on
the NumPy version, so a run that never fills the cache never compiles this.
"""

from __future__ import annotations

import math

import numpy as np

from numba import njit

from .compile import kernel

__all__ = ["view_matrix", "view_row_slots"]

_DEG_PER_RAD = 180.0 / math.pi


@njit(cache=True)
def _axes(d0, d1, d2, vertical_eps):  # noqa: ANN001, ANN202
    """Forward, right and up unit vectors of a camera axis, as ``_view_matrix`` builds them."""
    norm = math.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
    f0, f1, f2 = d0 / norm, d1 / norm, d2 / norm
    horiz = math.hypot(f0, f1)
    if horiz <= vertical_eps:
        r0, r1 = 0.0, -1.0
    else:
        r0, r1 = f1 / horiz, -f0 / horiz
    r2 = 0.0
    # np.cross(right, f), term for term
    u0 = r1 * f2 - r2 * f1
    u1 = r2 * f0 - r0 * f2
    u2 = r0 * f1 - r1 * f0
    return f0, f1, f2, r0, r1, r2, u0, u1, u2


@njit(cache=True)
def _seen(ax, vx, vy, vz, cone, limit_a_deg, limit_b_deg):  # noqa: ANN001, ANN202
    """Whether vector (vx, vy, vz) lies in the view of the axes ``ax`` (see :func:`view_matrix`)."""
    f0, f1, f2, r0, r1, r2, u0, u1, u2 = ax
    fwd = f0 * vx + f1 * vy + f2 * vz
    rc = r0 * vx + r1 * vy + r2 * vz
    uc = u0 * vx + u1 * vy + u2 * vz
    if cone:
        if vx == 0.0 and vy == 0.0 and vz == 0.0:
            return False
        return math.atan2(math.hypot(rc, uc), fwd) * _DEG_PER_RAD <= limit_a_deg
    if fwd > 0.0:
        return (math.atan2(abs(rc), fwd) * _DEG_PER_RAD <= limit_a_deg
                and math.atan2(abs(uc), fwd) * _DEG_PER_RAD <= limit_b_deg)
    return False


@kernel(sig="f8[:,:] f8[:,:] b1 f8 f8 f8", stages=(), compile_s=1.0)
def view_matrix(dirs, vectors, cone, limit_a_deg, limit_b_deg, vertical_eps):  # noqa: ANN001, ANN201
    """(c, m) bool: which of ``vectors`` (m, 3) lie in the view of each camera axis ``dirs`` (c, 3).

    ``cone``: angle to the axis <= ``limit_a_deg`` (a zero vector is never in view);
    otherwise forward component > 0, horizontal image angle <= ``limit_a_deg`` and
    vertical <= ``limit_b_deg``. The limits already hold the half field of view plus
    the tolerance; ``vertical_eps`` is the horizontal length below which an axis counts
    as vertical (its right vector is then -y).
    """
    c = dirs.shape[0]
    m = vectors.shape[0]
    out = np.zeros((c, m), np.bool_)
    for k in range(c):
        ax = _axes(dirs[k, 0], dirs[k, 1], dirs[k, 2], vertical_eps)
        for j in range(m):
            out[k, j] = _seen(ax, vectors[j, 0], vectors[j, 1], vectors[j, 2], cone, limit_a_deg, limit_b_deg)
    return out


@kernel(sig="f8[:] f8[:,:] f8[:] i4[:] i8 b1 f8 f8 f8", stages=(), compile_s=1.0)
def view_row_slots(axis, centroids, origin, faces, first_slot, cone, limit_a_deg, limit_b_deg,
                   vertical_eps):  # noqa: ANN001, ANN201
    """Slot ids ``first_slot + j`` (ascending int64) of the faces ``faces[j]`` in the view of one camera.

    The camera at ``origin`` (3,) looks along ``axis`` (3,); the vector to face ``f`` is
    ``centroids[f] - origin``, so the result equals ``flatnonzero(view_matrix(axis[None],
    centroids[faces] - origin)[0]) + first_slot`` without building the vectors.
    """
    ax = _axes(axis[0], axis[1], axis[2], vertical_eps)
    m = faces.shape[0]
    buf = np.empty(m, np.int64)
    n = 0
    o0, o1, o2 = origin[0], origin[1], origin[2]
    for j in range(m):
        f = faces[j]
        if _seen(ax, centroids[f, 0] - o0, centroids[f, 1] - o1, centroids[f, 2] - o2, cone, limit_a_deg,
                 limit_b_deg):
            buf[n] = first_slot + j
            n += 1
    return buf[:n].copy()
