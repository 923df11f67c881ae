"""Numba kernels of the paper's genetic algorithm, each with a NumPy reference twin.

Every kernel ``foo`` here has a pure-Python/NumPy twin ``foo_ref`` with the
same signature and the same result (bit for bit for integer outputs, to a
tight tolerance for float sums whose order differs). Kernels never draw
random numbers: the caller draws uniforms in ``[0, 1)`` with its
``numpy.random.Generator`` and passes them in, so a seed alone reproduces a
run. ``prange`` runs only over independent rows (individuals); every float
sum inside a row is sequential, so results do not depend on the thread count.

Graph arguments are the CSR arrays of :class:`missionplan.problem.CoverageProblem`:
``indptr`` (n + 1,) int64 and ``indices`` (e,) int32, rows sorted ascending.
A *population* is a padded array ``X`` (m, w) int32 (pad value -1) with the
used lengths ``lens`` (m,) int32.
"""

from __future__ import annotations

import numpy as np
from numba import njit, prange

__all__ = [
    "evaluate_population",
    "evaluate_population_ref",
    "random_walks",
    "random_walks_ref",
    "mutate_population",
    "mutate_population_ref",
    "count_pairs",
    "count_pairs_ref",
    "crossover_population",
    "crossover_population_ref",
    "crossover_one_ref",
    "astar_path",
    "astar_path_ref",
]


# --------------------------------------------------------------------------- helpers


@njit(cache=True)
def _adj_or_eq(a, b, indptr, indices):
    """True when nodes ``a`` and ``b`` are equal or graph neighbours (binary search)."""
    if a == b:
        return True
    lo = indptr[a]
    hi = indptr[a + 1]
    while lo < hi:
        mid = (lo + hi) // 2
        v = indices[mid]
        if v < b:
            lo = mid + 1
        elif v > b:
            hi = mid
        else:
            return True
    return False


@njit(cache=True)
def _common(a, b, exclude, k, indptr, indices):
    """Common neighbours of ``a`` and ``b`` other than ``exclude`` (sorted-row merge).

    With ``k < 0`` returns their number; otherwise the ``k``-th of them in
    ascending order (-1 if there are fewer). With ``a == b`` the neighbours of ``a``.
    """
    i = indptr[a]
    ie = indptr[a + 1]
    j = indptr[b]
    je = indptr[b + 1]
    c = 0
    while i < ie and j < je:
        x = indices[i]
        y = indices[j]
        if x < y:
            i += 1
        elif x > y:
            j += 1
        else:
            if x != exclude:
                if c == k:
                    return x
                c += 1
            i += 1
            j += 1
    return c if k < 0 else -1


def _adj_or_eq_ref(a: int, b: int, indptr: np.ndarray, indices: np.ndarray) -> bool:
    return a == b or bool(np.isin(b, indices[indptr[a] : indptr[a + 1]]))


def _common_ref(a: int, b: int, exclude: int, indptr: np.ndarray, indices: np.ndarray) -> np.ndarray:
    c = np.intersect1d(indices[indptr[a] : indptr[a + 1]], indices[indptr[b] : indptr[b + 1]])
    return c[c != exclude]


def _choose(u: float, count: int) -> int:
    """Index in [0, count) from a uniform ``u`` (same rule as the kernels)."""
    return min(int(float(u) * count), count - 1)


# --------------------------------------------------------------------------- fitness


@njit(cache=True, parallel=True)
def evaluate_population(X, lens, points, vis_indptr, vis_faces, face_area, face_weight,
                        total_area, target, alpha):
    """Coverage (Eq. 2), path length and fitness (Eq. 1) of every row of ``X``.

    Parameters
    ----------
    X : (m, w) int32
        Padded paths (node ids).
    lens : (m,) int32
        Used length of each row.
    points : (n, 3) float64
        Node positions, metres.
    vis_indptr : (n + 1,) int64
    vis_faces : (nnz,) int32
        CSR visibility (faces visible from each node).
    face_area : (f,) float64
        Face areas, square metres.
    face_weight : (f,) int32
        Distinct viewing nodes each face needs.
    total_area : float
        Total target area, square metres (coverage denominator).
    target : float
        Coverage target in (0, 1].
    alpha : float
        Penalty constant of Eq. 1.

    Returns
    -------
    coverage : (m,) float64
    length_m : (m,) float64
    fitness : (m,) float64
    """
    m = X.shape[0]
    n_faces = face_area.shape[0]
    coverage = np.empty(m, np.float64)
    length = np.empty(m, np.float64)
    fitness = np.empty(m, np.float64)
    for r in prange(m):
        counts = np.zeros(n_faces, np.int32)
        L = lens[r]
        s = 0.0
        for i in range(1, L):
            a = X[r, i - 1]
            b = X[r, i]
            dx = points[b, 0] - points[a, 0]
            dy = points[b, 1] - points[a, 1]
            dz = points[b, 2] - points[a, 2]
            s += np.sqrt(dx * dx + dy * dy + dz * dz)
        length[r] = s
        nodes = np.sort(X[r, :L])
        for i in range(L):
            v = nodes[i]
            if i > 0 and v == nodes[i - 1]:
                continue
            for e in range(vis_indptr[v], vis_indptr[v + 1]):
                counts[vis_faces[e]] += 1
        covered = 0.0
        for j in range(n_faces):
            if counts[j] >= face_weight[j]:
                covered += face_area[j]
        cov = covered / total_area if total_area > 0.0 else 0.0
        coverage[r] = cov
        if cov >= target:
            fitness[r] = -s
        else:
            fitness[r] = -alpha / max(cov, 1e-12)
    return coverage, length, fitness


def evaluate_population_ref(X, lens, points, vis_indptr, vis_faces, face_area, face_weight,
                            total_area, target, alpha):
    """NumPy twin of :func:`evaluate_population`."""
    m = X.shape[0]
    n_faces = face_area.shape[0]
    coverage = np.empty(m)
    length = np.empty(m)
    fitness = np.empty(m)
    for r in range(m):
        path = X[r, : lens[r]]
        steps = np.diff(points[path], axis=0)
        length[r] = float(np.sqrt((steps**2).sum(axis=1)).sum()) if len(path) > 1 else 0.0
        nodes = np.unique(path)
        if nodes.size:
            faces = np.concatenate([vis_faces[vis_indptr[v] : vis_indptr[v + 1]] for v in nodes])
        else:
            faces = np.zeros(0, np.int32)
        counts = np.bincount(faces, minlength=n_faces)
        cov = float(face_area[counts >= face_weight].sum() / total_area) if total_area > 0 else 0.0
        coverage[r] = cov
        fitness[r] = -length[r] if cov >= target else -alpha / max(cov, 1e-12)
    return coverage, length, fitness


# --------------------------------------------------------------------------- random walks


@njit(cache=True, parallel=True)
def random_walks(starts, u, indptr, indices):
    """Random walks on the graph, one per start node.

    Parameters
    ----------
    starts : (m,) int32
        First node of each walk.
    u : (m, w) float64
        Uniforms in [0, 1); step ``s`` of walk ``r`` takes neighbour
        ``floor(u[r, s] * degree)`` (``u[:, 0]`` is unused). The walk length is ``w``.

    Returns
    -------
    X : (m, w) int32
        Walks (-1 padded after a node without neighbours).
    lens : (m,) int32
    """
    m, w = u.shape
    X = np.full((m, w), -1, np.int32)
    lens = np.zeros(m, np.int32)
    for r in prange(m):
        node = starts[r]
        X[r, 0] = node
        n = 1
        for s in range(1, w):
            deg = indptr[node + 1] - indptr[node]
            if deg == 0:
                break
            k = min(np.int64(u[r, s] * deg), deg - 1)
            node = indices[indptr[node] + k]
            X[r, n] = node
            n += 1
        lens[r] = n
    return X, lens


def random_walks_ref(starts, u, indptr, indices):
    """NumPy twin of :func:`random_walks`."""
    m, w = u.shape
    X = np.full((m, w), -1, np.int32)
    lens = np.zeros(m, np.int32)
    for r in range(m):
        node = int(starts[r])
        walk = [node]
        for s in range(1, w):
            row = indices[indptr[node] : indptr[node + 1]]
            if row.size == 0:
                break
            node = int(row[_choose(u[r, s], row.size)])
            walk.append(node)
        X[r, : len(walk)] = walk
        lens[r] = len(walk)
    return X, lens


# --------------------------------------------------------------------------- mutation
#
# The mutation keeps the face view counts of the path it is rewriting (distinct
# nodes, Eq. 2) so that "add" and "change" can aim at faces the path leaves
# uncovered while it is below the coverage target. ``mult[v]`` is how many
# times node ``v`` occurs in the current path (rewritten part + original rest),
# ``counts[f]`` the number of distinct path nodes seeing face ``f`` and
# ``state[0]`` the covered area (faces with counts >= weight). Float sums run in
# a fixed order, the same in the kernel and its twin.


@njit(cache=True)
def _enter(v, mult, counts, state, vis_indptr, vis_faces, face_area, face_weight):
    """Node ``v`` joins the path once more (its faces count when it is new)."""
    if mult[v] == 0:
        for e in range(vis_indptr[v], vis_indptr[v + 1]):
            f = vis_faces[e]
            counts[f] += 1
            if counts[f] == face_weight[f]:
                state[0] += face_area[f]
    mult[v] += 1


@njit(cache=True)
def _leave(v, mult, counts, state, vis_indptr, vis_faces, face_area, face_weight):
    """One occurrence of node ``v`` leaves the path (its faces stop counting at the last one)."""
    mult[v] -= 1
    if mult[v] == 0:
        for e in range(vis_indptr[v], vis_indptr[v + 1]):
            f = vis_faces[e]
            if counts[f] == face_weight[f]:
                state[0] -= face_area[f]
            counts[f] -= 1


@njit(cache=True)
def _gain(v, mult, counts, vis_indptr, vis_faces, face_area, face_weight):
    """Area of still-uncovered faces that node ``v`` would add (0 when ``v`` is on the path)."""
    g = 0.0
    if mult[v] > 0:
        return g
    for e in range(vis_indptr[v], vis_indptr[v + 1]):
        f = vis_faces[e]
        if counts[f] < face_weight[f]:
            g += face_area[f]
    return g


@njit(cache=True)
def _loss(v, mult, counts, vis_indptr, vis_faces, face_area, face_weight):
    """Area that drops below its weight when one occurrence of ``v`` leaves the path."""
    g = 0.0
    if mult[v] != 1:
        return g
    for e in range(vis_indptr[v], vis_indptr[v + 1]):
        f = vis_faces[e]
        if counts[f] == face_weight[f]:
            g += face_area[f]
    return g


@njit(cache=True)
def _mutate_one(path, L, u, ger, c_change, c_add, cap, indptr, indices, vis_indptr, vis_faces, face_area,
                face_weight, target_area, hops, out, mult, counts, stamp, parent, queue, depth):
    """Stream ``path`` into ``out`` applying change / add / delete; returns the new length.

    Point ``i`` mutates when ``u[i, 0] < ger``; the kind is change when
    ``u[i, 1] < c_change``, add when ``< c_add``, delete otherwise; ``u[i, 2]``
    chooses among the candidate nodes when the choice is random. The neighbours
    considered are those of the path as already rewritten (``out``) on the left
    and of the original on the right, so every emitted node is equal to or a
    neighbour of its predecessor.

    While the path's covered area is below ``target_area``:

    * change takes the common neighbour with the largest positive net gain
      (uncovered area it adds minus area lost with the replaced node); the
      random choice when none gains;
    * add makes an excursion ``node, r1, .., x, .., r1, node`` along a
      fewest-hop route to the node ``x`` within ``hops`` hops that sees the
      largest uncovered area (first in breadth-first order on ties); the plain
      add when no node within reach sees anything new.

    ``mult``, ``counts`` (all 0), ``stamp``, ``parent``, ``queue``, ``depth``
    are scratch arrays of sizes n, f, n + 1, n, n, n. ``stamp`` holds no value
    above ``stamp[n]``, the last breadth-first tag used (0 at first); it is
    updated, so the same scratch serves the next path without clearing.
    """
    state = np.zeros(1, np.float64)
    for i in range(L):
        _enter(path[i], mult, counts, state, vis_indptr, vis_faces, face_area, face_weight)
    n_nodes = indptr.shape[0] - 1
    tag = stamp[n_nodes]
    n = 0
    for i in range(L):
        if n >= cap:
            break
        node = path[i]
        prev = out[n - 1] if n > 0 else -1
        nxt = path[i + 1] if i + 1 < L else -1
        if u[i, 0] >= ger:
            out[n] = node
            n += 1
            continue
        t = u[i, 1]
        directed = state[0] < target_area
        if t < c_change:
            # replace by a node adjacent to both sides (only one side at an end)
            if prev >= 0 and nxt >= 0:
                a = prev
                b = nxt
            elif prev >= 0:
                a = prev
                b = prev
            elif nxt >= 0:
                a = nxt
                b = nxt
            else:
                a = node
                b = node
            cnt = _common(a, b, node, -1, indptr, indices)
            new = node
            if cnt > 0:
                best = -1
                if directed:
                    lost = _loss(node, mult, counts, vis_indptr, vis_faces, face_area, face_weight)
                    best_net = 0.0
                    for k in range(cnt):
                        x = _common(a, b, node, k, indptr, indices)
                        net = _gain(x, mult, counts, vis_indptr, vis_faces, face_area, face_weight) - lost
                        if net > best_net:
                            best_net = net
                            best = x
                if best >= 0:
                    new = best
                else:
                    k = min(np.int64(u[i, 2] * cnt), cnt - 1)
                    new = _common(a, b, node, k, indptr, indices)
                _leave(node, mult, counts, state, vis_indptr, vis_faces, face_area, face_weight)
                _enter(new, mult, counts, state, vis_indptr, vis_faces, face_area, face_weight)
            out[n] = new
            n += 1
        elif t < c_add:
            out[n] = node
            n += 1
            best = -1
            bd = 0
            if directed and hops > 0:
                # breadth-first search up to `hops` hops for the best excursion target
                tag += 1
                stamp[node] = tag
                queue[0] = node
                depth[0] = 0
                qh = 0
                qt = 1
                bg = 0.0
                while qh < qt:
                    v = queue[qh]
                    dv = depth[qh]
                    qh += 1
                    if dv > 0:
                        g = _gain(v, mult, counts, vis_indptr, vis_faces, face_area, face_weight)
                        if g > bg:
                            bg = g
                            best = v
                            bd = dv
                    if dv == hops:
                        continue
                    for e in range(indptr[v], indptr[v + 1]):
                        w = indices[e]
                        if stamp[w] != tag:
                            stamp[w] = tag
                            parent[w] = v
                            queue[qt] = w
                            depth[qt] = dv + 1
                            qt += 1
            if best >= 0 and n + 2 * bd <= cap:
                v = best
                for s in range(bd - 1, -1, -1):
                    out[n + s] = v
                    v = parent[v]
                for s in range(bd - 1):
                    out[n + bd + s] = out[n + bd - 2 - s]
                out[n + 2 * bd - 1] = node
                for s in range(2 * bd):
                    _enter(out[n + s], mult, counts, state, vis_indptr, vis_faces, face_area, face_weight)
                n += 2 * bd
            else:
                b = nxt if nxt >= 0 else node
                cnt = _common(node, b, -1, -1, indptr, indices)
                if cnt > 0:
                    if n < cap:
                        k = min(np.int64(u[i, 2] * cnt), cnt - 1)
                        out[n] = _common(node, b, -1, k, indptr, indices)
                        _enter(out[n], mult, counts, state, vis_indptr, vis_faces, face_area, face_weight)
                        n += 1
                else:
                    # detour: out to a neighbour and back
                    deg = indptr[node + 1] - indptr[node]
                    if deg > 0 and n + 1 < cap:
                        k = min(np.int64(u[i, 2] * deg), deg - 1)
                        out[n] = indices[indptr[node] + k]
                        out[n + 1] = node
                        _enter(out[n], mult, counts, state, vis_indptr, vis_faces, face_area, face_weight)
                        _enter(node, mult, counts, state, vis_indptr, vis_faces, face_area, face_weight)
                        n += 2
        else:
            remaining = n + (L - i - 1)
            if remaining >= 1 and (prev < 0 or nxt < 0 or _adj_or_eq(prev, nxt, indptr, indices)):
                _leave(node, mult, counts, state, vis_indptr, vis_faces, face_area, face_weight)
                continue
            out[n] = node
            n += 1
    stamp[n_nodes] = tag
    return n


@njit(cache=True)
def _clear_cover(out, n, mult, counts, vis_indptr, vis_faces):
    """Zero ``mult`` and ``counts`` after a path ``out[:n]`` was mutated (they are 0 off its nodes)."""
    for s in range(n):
        v = out[s]
        if mult[v] != 0:
            mult[v] = 0
            for e in range(vis_indptr[v], vis_indptr[v + 1]):
                counts[vis_faces[e]] = 0


@njit(cache=True, parallel=True)
def mutate_population(X, lens, u, ger, c_change, c_add, cap, indptr, indices, vis_indptr, vis_faces,
                      face_area, face_weight, target_area, hops):
    """Change / add / delete mutation of every row (see :func:`_mutate_one`).

    Parameters
    ----------
    X : (m, w) int32
    lens : (m,) int32
    u : (m, k, 3) float32 or float64
        Uniforms; ``k >= lens.max()``.
    ger : float
        Chance per point to mutate.
    c_change, c_add : float
        Cumulative shares of change and change+add among mutations.
    cap : int
        Maximum path length (nodes); the output width.
    indptr, indices : CSR graph.
    vis_indptr : (n + 1,) int64
    vis_faces : (nnz,) int32
        CSR visibility.
    face_area : (f,) float64, square metres
    face_weight : (f,) int32
    target_area : float
        Covered area (square metres) below which add and change aim at uncovered faces.
    hops : int
        Reach of the directed add (0: plain adds only).

    Returns
    -------
    Y : (m, cap) int32
    lens_out : (m,) int32
    """
    m = X.shape[0]
    n_nodes = indptr.shape[0] - 1
    n_faces = face_area.shape[0]
    Y = np.full((m, cap), -1, np.int32)
    lens_out = np.zeros(m, np.int32)
    # scratch once per block of rows (cleared along each mutated path), not once per row
    n_blocks = min(m, 16)
    for t in prange(n_blocks):
        mult = np.zeros(n_nodes, np.int32)
        counts = np.zeros(n_faces, np.int32)
        stamp = np.zeros(n_nodes + 1, np.int32)
        parent = np.empty(n_nodes, np.int32)
        queue = np.empty(n_nodes, np.int32)
        depth = np.empty(n_nodes, np.int32)
        for r in range(t * m // n_blocks, (t + 1) * m // n_blocks):
            lens_out[r] = _mutate_one(X[r], lens[r], u[r], ger, c_change, c_add, cap, indptr, indices,
                                      vis_indptr, vis_faces, face_area, face_weight, target_area, hops, Y[r],
                                      mult, counts, stamp, parent, queue, depth)
            # a path cut at ``cap`` leaves its unread rest entered: clear along the input too
            _clear_cover(Y[r], lens_out[r], mult, counts, vis_indptr, vis_faces)
            _clear_cover(X[r], lens[r], mult, counts, vis_indptr, vis_faces)
    return Y, lens_out


class _Cover:
    """Reference twin of the kernel's path coverage state (``mult``, ``counts``, covered area)."""

    def __init__(self, path, vis_indptr, vis_faces, face_area, face_weight):
        self.vi, self.vf, self.area, self.w = vis_indptr, vis_faces, face_area, face_weight
        self.mult: dict[int, int] = {}
        self.counts = np.zeros(face_area.shape[0], np.int64)
        self.covered = 0.0
        for v in path:
            self.enter(int(v))

    def faces(self, v: int) -> np.ndarray:
        return self.vf[self.vi[v] : self.vi[v + 1]]

    def enter(self, v: int) -> None:
        if self.mult.get(v, 0) == 0:
            for f in self.faces(v):
                self.counts[f] += 1
                if self.counts[f] == self.w[f]:
                    self.covered += float(self.area[f])
        self.mult[v] = self.mult.get(v, 0) + 1

    def leave(self, v: int) -> None:
        self.mult[v] -= 1
        if self.mult[v] == 0:
            for f in self.faces(v):
                if self.counts[f] == self.w[f]:
                    self.covered -= float(self.area[f])
                self.counts[f] -= 1

    def gain(self, v: int) -> float:
        g = 0.0
        if self.mult.get(v, 0) > 0:
            return g
        for f in self.faces(v):
            if self.counts[f] < self.w[f]:
                g += float(self.area[f])
        return g

    def loss(self, v: int) -> float:
        g = 0.0
        if self.mult.get(v, 0) != 1:
            return g
        for f in self.faces(v):
            if self.counts[f] == self.w[f]:
                g += float(self.area[f])
        return g


def excursion_ref(cover: _Cover, node: int, hops: int, indptr, indices) -> list[int]:
    """Route ``[r1, .., x]`` to the best excursion target within ``hops`` hops (empty when none gains)."""
    parent = {node: -1}
    level = [node]
    best, best_gain, best_route = -1, 0.0, []
    order: list[tuple[int, int]] = []  # breadth-first order (node, depth)
    for d in range(1, hops + 1):
        nxt_level = []
        for v in level:
            for w in indices[indptr[v] : indptr[v + 1]]:
                w = int(w)
                if w not in parent:
                    parent[w] = v
                    nxt_level.append(w)
                    order.append((w, d))
        level = nxt_level
    for v, d in order:
        g = cover.gain(v)
        if g > best_gain:
            best, best_gain = v, g
    if best < 0:
        return best_route
    v = best
    while v != node:
        best_route.append(v)
        v = parent[v]
    return best_route[::-1]


def mutate_one_ref(path, u, ger, c_change, c_add, cap, indptr, indices, vis_indptr, vis_faces, face_area,
                   face_weight, target_area, hops) -> np.ndarray:
    """Reference twin of the single-path mutation; returns the new path (k,) int32."""
    L = len(path)
    cover = _Cover(path, vis_indptr, vis_faces, face_area, face_weight)
    out: list[int] = []
    for i in range(L):
        if len(out) >= cap:
            break
        node = int(path[i])
        prev = out[-1] if out else -1
        nxt = int(path[i + 1]) if i + 1 < L else -1
        if u[i, 0] >= ger:
            out.append(node)
            continue
        t = u[i, 1]
        directed = cover.covered < target_area
        if t < c_change:
            if prev >= 0 and nxt >= 0:
                a, b = prev, nxt
            elif prev >= 0:
                a = b = prev
            elif nxt >= 0:
                a = b = nxt
            else:
                a = b = node
            cand = _common_ref(a, b, node, indptr, indices)
            new = node
            if cand.size:
                best = -1
                if directed:
                    lost = cover.loss(node)
                    best_net = 0.0
                    for x in cand:
                        net = cover.gain(int(x)) - lost
                        if net > best_net:
                            best_net, best = net, int(x)
                new = best if best >= 0 else int(cand[_choose(u[i, 2], cand.size)])
                cover.leave(node)
                cover.enter(new)
            out.append(new)
        elif t < c_add:
            out.append(node)
            route = excursion_ref(cover, node, hops, indptr, indices) if directed and hops > 0 else []
            if route and len(out) + 2 * len(route) <= cap:
                loop = route + route[-2::-1] + [node]
                for v in loop:
                    cover.enter(v)
                out.extend(loop)
                continue
            b = nxt if nxt >= 0 else node
            cand = _common_ref(node, b, -1, indptr, indices)
            if cand.size:
                if len(out) < cap:
                    x = int(cand[_choose(u[i, 2], cand.size)])
                    cover.enter(x)
                    out.append(x)
            else:
                row = indices[indptr[node] : indptr[node + 1]]
                if row.size and len(out) + 1 < cap:
                    x = int(row[_choose(u[i, 2], row.size)])
                    cover.enter(x)
                    cover.enter(node)
                    out.extend([x, node])
        else:
            remaining = len(out) + (L - i - 1)
            if remaining >= 1 and (prev < 0 or nxt < 0 or _adj_or_eq_ref(prev, nxt, indptr, indices)):
                cover.leave(node)
                continue
            out.append(node)
    return np.asarray(out, np.int32)


def mutate_population_ref(X, lens, u, ger, c_change, c_add, cap, indptr, indices, vis_indptr, vis_faces,
                          face_area, face_weight, target_area, hops):
    """NumPy twin of :func:`mutate_population`."""
    m = X.shape[0]
    Y = np.full((m, cap), -1, np.int32)
    lens_out = np.zeros(m, np.int32)
    for r in range(m):
        p = mutate_one_ref(X[r, : lens[r]], u[r], ger, c_change, c_add, cap, indptr, indices, vis_indptr,
                           vis_faces, face_area, face_weight, target_area, hops)
        Y[r, : p.size] = p
        lens_out[r] = p.size
    return Y, lens_out


# --------------------------------------------------------------------------- crossover
#
# One-point path crossover at a neighbouring pair. A *neighbouring pair*
# ``(i, j)`` of parents A (length LA) and B (length LB) is one where ``A[i]``
# and ``B[j]`` are equal or graph neighbours, and (when ``max_offset < 1``)
# their relative positions are close: ``|i / LA - j / LB| <= max_offset``.
# Pairs are ranked in (i, then j) order. DESIGN.md: GER is the chance per
# neighbouring pair; the pair selection is "each pair selected with chance
# GER, the switch at one selected pair chosen uniformly". With P pairs that is
# the same distribution as: no switch with chance (1 - GER)^P, else the switch
# at a uniformly chosen pair (by symmetry every pair is equally likely to be
# the chosen one given at least one is selected). The kernels use this form
# with two uniforms per couple: ``u[c, 0] < 1 - (1 - ger)^P`` switches,
# ``u[c, 1]`` picks the rank ``min(floor(u[c, 1] * P), P - 1)``.
#
# Children of a switch at (i, j): child 1 = A[:i+1] + B[j:], child 2 =
# B[:j+1] + A[i:]; both junctions are the pair (A[i], B[j]), and when
# A[i] == B[j] the repeated node is dropped. Children are cut at ``cap``.
# Without a switch the children are copies of A and B (cut at ``cap``).


@njit(cache=True)
def _pair_ok(i, j, LA, LB, max_offset):
    """True when positions ``i`` of A and ``j`` of B are close enough (always when max_offset >= 1)."""
    if max_offset >= 1.0:
        return True
    return abs(i / LA - j / LB) <= max_offset


@njit(cache=True)
def _link(B, LB, head, link):
    """Positions of each node in ``B`` as linked lists, ascending: ``head[v]`` first, ``link[j]`` next."""
    for j in range(LB - 1, -1, -1):
        v = B[j]
        link[j] = head[v]
        head[v] = j


@njit(cache=True)
def _unlink(B, LB, head):
    """Restore ``head`` to all -1 after :func:`_link`."""
    for j in range(LB):
        head[B[j]] = -1


@njit(cache=True)
def _row_count(A, i, LA, LB, head, link, max_offset, indptr, indices):
    """Number of neighbouring pairs ``(i, j)`` for one ``i`` (B linked into ``head``/``link``)."""
    v0 = A[i]
    c = 0
    j = head[v0]
    while j >= 0:
        if _pair_ok(i, j, LA, LB, max_offset):
            c += 1
        j = link[j]
    for e in range(indptr[v0], indptr[v0 + 1]):
        j = head[indices[e]]
        while j >= 0:
            if _pair_ok(i, j, LA, LB, max_offset):
                c += 1
            j = link[j]
    return c


@njit(cache=True)
def _kth_in_row(A, i, LA, LB, head, link, max_offset, k, indptr, indices, scratch):
    """The ``k``-th smallest ``j`` among the pairs ``(i, j)`` of row ``i``."""
    v0 = A[i]
    c = 0
    j = head[v0]
    while j >= 0:
        if _pair_ok(i, j, LA, LB, max_offset):
            scratch[c] = j
            c += 1
        j = link[j]
    for e in range(indptr[v0], indptr[v0 + 1]):
        j = head[indices[e]]
        while j >= 0:
            if _pair_ok(i, j, LA, LB, max_offset):
                scratch[c] = j
                c += 1
            j = link[j]
    row = np.sort(scratch[:c])
    return row[k]


@njit(cache=True)
def _cut_one(A, LA, B, LB, u0, u1, ger, max_offset, indptr, indices, head, link, scratch):
    """The switch pair ``(i, j)`` of one couple, ``(-1, -1)`` for none; also the pair count."""
    _link(B, LB, head, link)
    P = 0
    for i in range(LA):
        P += _row_count(A, i, LA, LB, head, link, max_offset, indptr, indices)
    ci = -1
    cj = -1
    if P > 0 and u0 < 1.0 - (1.0 - ger) ** np.float64(P):
        r = min(np.int64(u1 * P), P - 1)
        for i in range(LA):
            c = _row_count(A, i, LA, LB, head, link, max_offset, indptr, indices)
            if r < c:
                ci = i
                cj = _kth_in_row(A, i, LA, LB, head, link, max_offset, r, indptr, indices, scratch)
                break
            r -= c
    _unlink(B, LB, head)
    return ci, cj, P


@njit(cache=True)
def _splice(A, i, B, j, LB, cap, out):
    """Write ``A[:i+1] + B[j:]`` (junction repeat dropped, cut at ``cap``) into ``out``; returns its length."""
    n = 0
    for s in range(i + 1):
        if n >= cap:
            return n
        out[n] = A[s]
        n += 1
    start = j + 1 if B[j] == A[i] else j
    for s in range(start, LB):
        if n >= cap:
            return n
        out[n] = B[s]
        n += 1
    return n


@njit(cache=True, parallel=True)
def count_pairs(X, lens, ia, ib, max_offset, indptr, indices):
    """Neighbouring pairs between parents ``X[ia[c]]`` and ``X[ib[c]]``.

    Returns
    -------
    counts : (m,) int64
    """
    m = ia.shape[0]
    counts = np.zeros(m, np.int64)
    for c in prange(m):
        head = np.full(indptr.shape[0] - 1, -1, np.int32)
        a = ia[c]
        b = ib[c]
        LA = lens[a]
        LB = lens[b]
        link = np.empty(LB, np.int32)
        _link(X[b], LB, head, link)
        s = 0
        for i in range(LA):
            s += _row_count(X[a], i, LA, LB, head, link, max_offset, indptr, indices)
        counts[c] = s
    return counts


def _pairs_ref(A, B, max_offset, indptr, indices) -> list[tuple[int, int]]:
    """All neighbouring pairs (i, j) in rank order (i, then j)."""
    LA, LB = len(A), len(B)
    return [(i, j) for i in range(LA) for j in range(LB)
            if _adj_or_eq_ref(int(A[i]), int(B[j]), indptr, indices)
            and (max_offset >= 1.0 or abs(i / LA - j / LB) <= max_offset)]


def count_pairs_ref(X, lens, ia, ib, max_offset, indptr, indices):
    """NumPy twin of :func:`count_pairs`."""
    return np.array([len(_pairs_ref(X[a, : lens[a]], X[b, : lens[b]], max_offset, indptr, indices))
                     for a, b in zip(ia, ib)], np.int64)


@njit(cache=True, parallel=True)
def crossover_population(X, lens, ia, ib, u, ger, max_offset, cap, indptr, indices):
    """Two children per parent couple ``(X[ia[c]], X[ib[c]])`` (one-point crossover, see above).

    Parameters
    ----------
    X : (m0, w) int32
    lens : (m0,) int32
    ia, ib : (m,) int64
        Parent rows of each couple.
    u : (m, 2) float32 or float64
        Uniforms: ``u[c, 0]`` decides whether couple ``c`` switches, ``u[c, 1]`` which pair.
    ger : float
        Chance per neighbouring pair that it is selected.
    max_offset : float
        Largest relative position offset of a pair (>= 1: every neighbouring pair).
    cap : int
        Maximum child length (nodes); the output width.

    Returns
    -------
    Y : (2 m, cap) int32
        Child 1 of couple ``c`` in row ``c``, child 2 in row ``m + c``; -1 padded.
    lens_out : (2 m,) int32
    cut : (m, 2) int32
        The switch pair ``(i, j)`` of each couple, ``(-1, -1)`` for none.
    """
    m = ia.shape[0]
    Y = np.full((2 * m, cap), -1, np.int32)
    lens_out = np.zeros(2 * m, np.int32)
    cut = np.full((m, 2), -1, np.int32)
    for c in prange(m):
        head = np.full(indptr.shape[0] - 1, -1, np.int32)
        a = ia[c]
        b = ib[c]
        A = X[a]
        B = X[b]
        LA = lens[a]
        LB = lens[b]
        link = np.empty(LB, np.int32)
        scratch = np.empty(LB, np.int32)
        ci, cj, _ = _cut_one(A, LA, B, LB, u[c, 0], u[c, 1], ger, max_offset, indptr, indices, head, link, scratch)
        if ci < 0:
            la = min(LA, cap)
            lb = min(LB, cap)
            Y[c, :la] = A[:la]
            Y[m + c, :lb] = B[:lb]
            lens_out[c] = la
            lens_out[m + c] = lb
        else:
            cut[c, 0] = ci
            cut[c, 1] = cj
            lens_out[c] = _splice(A, ci, B, cj, LB, cap, Y[c])
            lens_out[m + c] = _splice(B, cj, A, ci, LA, cap, Y[m + c])
    return Y, lens_out, cut


def crossover_one_ref(A, B, u0, u1, ger, max_offset, cap, indptr, indices):
    """Reference twin of one couple's crossover.

    Returns
    -------
    child1, child2 : (k1,), (k2,) int32
    cut : tuple (i, j)
        The switch pair, ``(-1, -1)`` when there is none (children = parents).
    """
    A = np.asarray(A, np.int32)
    B = np.asarray(B, np.int32)
    pairs = _pairs_ref(A, B, max_offset, indptr, indices)
    P = len(pairs)
    if P == 0 or not float(u0) < 1.0 - (1.0 - ger) ** float(P):
        return A[:cap].copy(), B[:cap].copy(), (-1, -1)
    i, j = pairs[min(int(float(u1) * P), P - 1)]
    c1 = np.concatenate([A[: i + 1], B[j + 1 :] if B[j] == A[i] else B[j:]])[:cap]
    c2 = np.concatenate([B[: j + 1], A[i + 1 :] if A[i] == B[j] else A[i:]])[:cap]
    return c1.astype(np.int32), c2.astype(np.int32), (i, j)


def crossover_population_ref(X, lens, ia, ib, u, ger, max_offset, cap, indptr, indices):
    """NumPy twin of :func:`crossover_population`."""
    m = len(ia)
    Y = np.full((2 * m, cap), -1, np.int32)
    lens_out = np.zeros(2 * m, np.int32)
    cut = np.full((m, 2), -1, np.int32)
    for c, (a, b) in enumerate(zip(ia, ib)):
        c1, c2, ij = crossover_one_ref(X[a, : lens[a]], X[b, : lens[b]], u[c, 0], u[c, 1], ger, max_offset,
                                       cap, indptr, indices)
        Y[c, : c1.size] = c1
        Y[m + c, : c2.size] = c2
        lens_out[c], lens_out[m + c] = c1.size, c2.size
        cut[c] = ij
    return Y, lens_out, cut


# --------------------------------------------------------------------------- shortest path (A*)


@njit(cache=True)
def astar_path(src, dst, points, indptr, indices):
    """Shortest path by A* with Euclidean edge lengths and the Euclidean heuristic.

    The heuristic is consistent for Euclidean edge lengths, so the result is a
    shortest path (ties may be broken differently from Dijkstra).

    Returns
    -------
    path : (k,) int32
        Nodes from ``src`` to ``dst`` inclusive; empty when unreachable.
    """
    n = points.shape[0]
    g = np.full(n, np.inf)
    parent = np.full(n, -1, np.int32)
    closed = np.zeros(n, np.bool_)
    cap = 1024
    hf = np.empty(cap, np.float64)
    hn = np.empty(cap, np.int32)
    size = 0
    g[src] = 0.0
    dxs = points[dst, 0] - points[src, 0]
    dys = points[dst, 1] - points[src, 1]
    dzs = points[dst, 2] - points[src, 2]
    hf[0] = np.sqrt(dxs * dxs + dys * dys + dzs * dzs)
    hn[0] = src
    size = 1
    found = False
    while size > 0:
        v = hn[0]
        # pop
        size -= 1
        lf = hf[size]
        ln = hn[size]
        pos = 0
        while True:
            c = 2 * pos + 1
            if c >= size:
                break
            if c + 1 < size and (hf[c + 1] < hf[c] or (hf[c + 1] == hf[c] and hn[c + 1] < hn[c])):
                c += 1
            if hf[c] < lf or (hf[c] == lf and hn[c] < ln):
                hf[pos] = hf[c]
                hn[pos] = hn[c]
                pos = c
            else:
                break
        if size > 0:
            hf[pos] = lf
            hn[pos] = ln
        if closed[v]:
            continue
        closed[v] = True
        if v == dst:
            found = True
            break
        for e in range(indptr[v], indptr[v + 1]):
            w = indices[e]
            if closed[w]:
                continue
            dx = points[w, 0] - points[v, 0]
            dy = points[w, 1] - points[v, 1]
            dz = points[w, 2] - points[v, 2]
            ng = g[v] + np.sqrt(dx * dx + dy * dy + dz * dz)
            if ng < g[w]:
                g[w] = ng
                parent[w] = v
                hx = points[dst, 0] - points[w, 0]
                hy = points[dst, 1] - points[w, 1]
                hz = points[dst, 2] - points[w, 2]
                f = ng + np.sqrt(hx * hx + hy * hy + hz * hz)
                if size == cap:
                    cap *= 2
                    nf = np.empty(cap, np.float64)
                    nn = np.empty(cap, np.int32)
                    nf[:size] = hf[:size]
                    nn[:size] = hn[:size]
                    hf = nf
                    hn = nn
                pos = size
                size += 1
                while pos > 0:
                    par = (pos - 1) // 2
                    if f < hf[par] or (f == hf[par] and w < hn[par]):
                        hf[pos] = hf[par]
                        hn[pos] = hn[par]
                        pos = par
                    else:
                        break
                hf[pos] = f
                hn[pos] = w
    if not found:
        return np.zeros(0, np.int32)
    k = 1
    v = dst
    while v != src:
        v = parent[v]
        k += 1
    path = np.empty(k, np.int32)
    v = dst
    for i in range(k - 1, -1, -1):
        path[i] = v
        v = parent[v]
    return path


def astar_path_ref(src, dst, points, indptr, indices):
    """Reference twin of :func:`astar_path`: Dijkstra with :mod:`heapq` (same length, ties may differ)."""
    import heapq

    n = points.shape[0]
    g = np.full(n, np.inf)
    parent = np.full(n, -1, np.int64)
    g[src] = 0.0
    heap = [(0.0, int(src))]
    done = np.zeros(n, bool)
    while heap:
        d, v = heapq.heappop(heap)
        if done[v]:
            continue
        done[v] = True
        if v == dst:
            break
        for w in indices[indptr[v] : indptr[v + 1]]:
            nd = d + float(np.linalg.norm(points[w] - points[v]))
            if nd < g[w]:
                g[w] = nd
                parent[w] = v
                heapq.heappush(heap, (nd, int(w)))
    if not done[dst]:
        return np.zeros(0, np.int32)
    out = [int(dst)]
    while out[-1] != src:
        out.append(int(parent[out[-1]]))
    return np.asarray(out[::-1], np.int32)
