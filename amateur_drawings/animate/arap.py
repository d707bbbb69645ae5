"""As-rigid-as-possible shape manipulation (Igarashi, Moscovich and Hughes 2005), the paper's mesh deformer.

The two-step method: (1) a similarity-invariant fit of every triangle to the handle positions (one sparse linear
solve), (2a) each triangle's best similarity to its step-1 shape, scaled to a rotation, (2b) a second sparse solve
that pulls the mesh's edges towards those rotated rest triangles. Both system matrices are symmetric positive
definite and depend only on the rest mesh and where the handles sit in it, so they are built and factorised once per
character: by the C extension's envelope Cholesky after a reverse Cuthill-McKee ordering (:class:`SpdSystem`,
``_solve.c``), or, without it, SciPy's SuperLU (imported only then: SciPy's sparse modules took half of the
job's import time). Step 1's solution is linear in the handles and step 2a reads it only through two sums per
triangle, so both fold into one dense ``(2T, 2H)`` matrix built at set-up; step 2b's right-hand side is linear in
the per-triangle rotations, one sparse product. A frame costs a small dense product, a normalisation, a sparse
product and a solve of the x and y columns (all the clip's frames at once). Handles are soft constraints of weight
``handle_weight`` (squared in the normal equations), placed by barycentric coordinates in their rest triangle, so
joints need not be mesh vertices.
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numpy as np

from amateur_drawings.animate.errors import AnimationError
from amateur_drawings.animate.native import solve as native_solve


def _triplets_to_csr(rows: np.ndarray, cols: np.ndarray, values: np.ndarray, shape: tuple[int, int]) -> "Csr":
    """The CSR matrix of ``(row, col, value)`` triplets, duplicates summed."""
    rows, cols = np.asarray(rows, np.int64).ravel(), np.asarray(cols, np.int64).ravel()
    keys = rows * shape[1] + cols
    unique, inverse = np.unique(keys, return_inverse=True)
    data = np.bincount(inverse, weights=np.asarray(values, np.float64).ravel(), minlength=len(unique))
    indptr = np.zeros(shape[0] + 1, np.int64)
    np.cumsum(np.bincount(unique // shape[1], minlength=shape[0]), out=indptr[1:])
    return Csr(indptr, unique % shape[1], data, shape)


class Csr:
    """A sparse matrix in compressed rows (``indptr``, ``indices``, ``data``): times a dense matrix by the C
    extension, or by SciPy without it."""

    def __init__(self, indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, shape: tuple[int, int]):
        self.indptr, self.indices, self.data, self.shape = indptr, indices, data, shape
        self._native = native_solve

    def __matmul__(self, dense: np.ndarray) -> np.ndarray:
        dense = np.ascontiguousarray(dense, dtype=np.float64)
        vector = dense.ndim == 1
        columns = 1 if vector else dense.shape[1]
        if self._native is None:
            out = self.scipy() @ dense
        else:
            out = np.empty((self.shape[0], columns))
            self._native.csr_matmul(self.indptr, self.indices, self.data, dense, columns, out)
        return out.reshape(-1) if vector else out

    def scipy(self):
        import scipy.sparse as sparse

        return sparse.csr_matrix((self.data, self.indices, self.indptr), shape=self.shape)


def reverse_cuthill_mckee(n: int, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """A reverse Cuthill-McKee ordering of the graph with edges ``rows[k] - cols[k]`` on ``n`` nodes (``order[i]``
    = the node placed i-th): breadth first from a node of least degree, neighbours by increasing degree, each
    connected piece in turn, reversed. It keeps a mesh's nonzeros near the diagonal, so an envelope (skyline)
    Cholesky factor stays small."""
    keep = rows != cols
    # The distinct pairs, sorted (np.unique's result, without the numpy.ma import it brings: 15 ms of start-up).
    pairs = np.sort(np.concatenate([rows[keep] * n + cols[keep], cols[keep] * n + rows[keep]]))
    pairs = pairs[np.concatenate([[True], pairs[1:] != pairs[:-1]])] if len(pairs) else pairs
    heads, tails = pairs // n, pairs % n
    degree = np.bincount(heads, minlength=n)
    starts = np.concatenate([[0], np.cumsum(degree)])
    # Each node's neighbours by increasing degree (stable: then by index).
    tails = tails[np.lexsort((tails, degree[tails], heads))]
    neighbours = [tails[starts[i]:starts[i + 1]].tolist() for i in range(n)]
    placed = np.zeros(n, dtype=bool)
    order: list[int] = []
    for seed in np.argsort(degree, kind="stable").tolist():
        if placed[seed]:
            continue
        placed[seed] = True
        front = len(order)
        order.append(seed)
        while front < len(order):
            for other in neighbours[order[front]]:
                if not placed[other]:
                    placed[other] = True
                    order.append(other)
            front += 1
    return np.asarray(order[::-1], dtype=np.int64)


class SpdSystem:
    """A symmetric positive definite ``(n, n)`` system from ``(row, col, value)`` triplets (both triangles; duplicates
    summed), factorised once: :meth:`solve` for one or many right-hand sides.

    With the C extension: the lower envelope in the ``order`` given (a reverse Cuthill-McKee ordering,
    :func:`reverse_cuthill_mckee`), its Cholesky factor (``_solve.envelope_factor``), and forward and back
    substitution of all columns at once (``_solve.envelope_solve``). Without it: SciPy's SuperLU on the same matrix
    (minimum degree ordering on A + A^T, symmetric mode)."""

    def __init__(self, n: int, rows: np.ndarray, cols: np.ndarray, values: np.ndarray, order: np.ndarray):
        rows, cols = np.asarray(rows, np.int64).ravel(), np.asarray(cols, np.int64).ravel()
        values = np.asarray(values, np.float64).ravel()
        self.n = n
        self.order = np.asarray(order, np.int64)
        self._native = native_solve
        if native_solve is None:
            from scipy.sparse.linalg import splu

            try:
                self._lu = splu(_triplets_to_csr(rows, cols, values, (n, n)).scipy().tocsc(),
                                permc_spec="MMD_AT_PLUS_A", options={"SymmetricMode": True})
            except RuntimeError as error:  # singular
                raise AnimationError(f"ARAP: the system is singular ({error}); is every mesh piece reached by a "
                                     "joint?") from None
            return
        rank = np.empty(n, np.int64)
        rank[self.order] = np.arange(n)
        r, c = rank[rows], rank[cols]
        lower = r >= c
        r, c, v = r[lower], c[lower], values[lower]
        first = np.arange(n, dtype=np.int64)
        np.minimum.at(first, r, c)
        self._first = first
        self._offsets = np.zeros(n + 1, np.int64)
        np.cumsum(np.arange(n) - first + 1, out=self._offsets[1:])
        self._envelope = np.bincount(self._offsets[r] + (c - first[r]), weights=v, minlength=int(self._offsets[-1]))
        try:
            native_solve.envelope_factor(self._first, self._offsets, self._envelope)
        except ValueError as error:  # not positive definite: a mesh piece without a handle
            raise AnimationError(f"ARAP: the system is singular ({error}); is every mesh piece reached by a "
                                 "joint?") from None

    @property
    def envelope_entries(self) -> int:
        """Entries of the stored factor (the envelope), for the bench; 0 on SciPy's path."""
        return 0 if self._native is None else len(self._envelope)

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        """``A^{-1} rhs`` for ``rhs`` of shape ``(n,)`` or ``(n, m)``."""
        rhs = np.asarray(rhs, dtype=np.float64)
        vector = rhs.ndim == 1
        columns = rhs.reshape(self.n, -1)
        if self._native is None:
            # Column by column: SuperLU's own many-column solve is several times slower per column.
            out = np.empty_like(columns)
            for column in range(columns.shape[1]):
                out[:, column] = self._lu.solve(np.ascontiguousarray(columns[:, column]))
        else:
            permuted = np.ascontiguousarray(columns[self.order])
            self._native.envelope_solve(self._first, self._offsets, self._envelope, permuted, permuted.shape[1])
            out = np.empty_like(permuted)
            out[self.order] = permuted
        return out.reshape(-1) if vector else out


#: Frames :meth:`ArapDeformer.deform` deforms together (a longer clip goes in chunks of this many, two at once).
DEFORM_CHUNK_FRAMES = 32


class ArapDeformer:
    """Deforms one rest mesh; build once per character, then call :meth:`deform` per frame (or for many frames)."""

    def __init__(self, vertices: np.ndarray, triangles: np.ndarray, handles_rest: np.ndarray,
                 handle_weight: float = 1000.0, follow: tuple[np.ndarray, int, int] | None = None,
                 max_stretch: float = 2.0):
        """``follow`` = ``(triangle indices, handle a, handle b)``: those triangles take the turn of the handle
        a -> b line in step 2a instead of their own fitted rotation, scaled by their step-1 similarity's scale
        clipped to ``[1, max_stretch]`` (they may stretch, never shrink). A skirt follows the pelvis so: moving
        with the thighs, it folded into a pouch between wide-apart legs (see mesh.skirt_triangles)."""
        self.vertices = np.asarray(vertices, dtype=np.float64)
        self.triangles = np.asarray(triangles, dtype=np.int64)
        handles_rest = np.asarray(handles_rest, dtype=np.float64).reshape(-1, 2)
        if len(self.triangles) == 0 or len(handles_rest) < 2:
            raise AnimationError("ARAP needs a mesh with triangles and at least two handles")
        self.handle_weight = float(handle_weight)
        num_vertices, num_handles = len(self.vertices), len(handles_rest)
        #: ``(H, V)`` dense barycentric weights: handle h's position is ``handle_matrix[h] @ vertices``.
        corners, weights = _barycentric_weights(self.vertices, self.triangles, handles_rest)  # (H, 3) each
        self.handle_matrix = np.zeros((num_handles, num_vertices))
        np.add.at(self.handle_matrix, (np.repeat(np.arange(num_handles), 3), corners.ravel()), weights.ravel())
        # A joint just outside the figure is tied to its closest mesh point; this offset keeps the rest pose at rest.
        self._handle_offsets = self.handle_matrix @ self.vertices - handles_rest
        weight_sq = self.handle_weight**2
        self._handle_matrix_t = weight_sq * self.handle_matrix.T  # (V, H)
        # Interleaved x, y (row 2v + d, column 2h + d).
        handle_matrix2_t = np.zeros((2 * num_vertices, 2 * num_handles))
        handle_matrix2_t[0::2, 0::2] = handle_matrix2_t[1::2, 1::2] = self._handle_matrix_t
        # Handle terms of the normal matrices: w^2 B^T B, per handle the outer product of its three weights.
        h_rows = np.repeat(corners, 3, axis=1).ravel()
        h_cols = np.tile(corners, (1, 3)).ravel()
        h_values = weight_sq * (weights[:, :, None] * weights[:, None, :]).ravel()
        # Step 1's normal matrix ((2V, 2V), interleaved x, y): S^T S from each row's five entries, and the handles'.
        s_cols, s_values = _similarity_rows(self.vertices, self.triangles)  # (6T, 5) each
        rows1 = np.concatenate([np.repeat(s_cols, 5, axis=1).ravel(), 2 * h_rows, 2 * h_rows + 1])
        cols1 = np.concatenate([np.tile(s_cols, (1, 5)).ravel(), 2 * h_cols, 2 * h_cols + 1])
        values1 = np.concatenate([(s_values[:, :, None] * s_values[:, None, :]).ravel(), h_values, h_values])
        # Step 2's ((V, V), x and y separately): E^T E of every triangle's three edges, and the handles'.
        edges = np.concatenate([self.triangles[:, [0, 1]], self.triangles[:, [1, 2]], self.triangles[:, [2, 0]]])
        a, b = edges[:, 0], edges[:, 1]
        rows2 = np.concatenate([a, b, a, b, h_rows])
        cols2 = np.concatenate([a, b, b, a, h_cols])
        values2 = np.concatenate([np.ones(2 * len(edges)), -np.ones(2 * len(edges)), h_values])
        order = reverse_cuthill_mckee(num_vertices, a, b)
        self._matrices = ((2 * num_vertices, rows1, cols1, values1), (num_vertices, rows2, cols2, values2))
        # Step 2's factorisation (it releases the GIL) runs on a second thread beside step 1's and the maps below.
        with ThreadPoolExecutor(1) as pool:
            step2 = pool.submit(SpdSystem, num_vertices, rows2, cols2, values2, order)
            self._step1 = SpdSystem(2 * num_vertices, rows1, cols1, values1,
                                    np.stack([2 * order, 2 * order + 1], axis=1).ravel())
            # Step 1's right-hand side is linear in the handles alone, so its solution is too: solve for the 2H
            # handle columns once here and a frame's step 1 becomes one small dense product.
            self._handle_matrix2_t = handle_matrix2_t
            step1_response = self._step1.solve(handle_matrix2_t)  # (2V, 2H)
            rest = self.vertices[self.triangles]  # (T, 3, 2)
            self._rest_centered = rest - rest.mean(axis=1, keepdims=True)
            # Step 2a's fit reads the step-1 shape through two sums per triangle, linear in the step-1 positions
            # (the rest triangle is centred, so the current centroid cancels): cos ~ sum_k rest_k . p_k and
            # sin ~ sum_k rest_k x p_k. Composed with step 1's response they become (T, 2H) dense maps of the
            # handles.
            self._fit_response = _fit(self._rest_centered, self.triangles, step1_response)  # (2T, 2H)
            # Step 2b's edge targets are the rest edges rotated by each triangle's (cos, sin), so E^T @ targets is
            # linear in (cos, sin) too: one (2V, 2T) sparse matrix gives the x and y right-hand sides.
            self._rotation_rhs = _rotation_rhs_matrix(self.triangles, self._rest_centered, num_vertices)
            self._step2 = step2.result()
        self._follow = None
        if follow is not None and len(follow[0]):
            followers, first, second = np.asarray(follow[0], dtype=np.int64), int(follow[1]), int(follow[2])
            line = handles_rest[second] - handles_rest[first]
            # A triangle's unnormalised fit is its similarity's scale times its rest second moment.
            moment = (self._rest_centered[followers] ** 2).sum(axis=(1, 2))
            self._follow = (followers, first, second, float(np.arctan2(line[1], line[0])), moment,
                            float(max_stretch))

    def deform(self, handles: np.ndarray) -> np.ndarray:
        """``(V, 2)`` vertex positions for handle positions ``(H, 2)``, or ``(F, V, 2)`` for ``(F, H, 2)``.

        Frames are independent: a clip's are deformed :data:`DEFORM_CHUNK_FRAMES` at a time on two threads (the
        products and the C substitutions release the GIL; chunks also keep the temporaries a few MB, where a whole
        clip's are tens of MB of fresh pages to fault in)."""
        handles = np.asarray(handles, dtype=np.float64)
        one = lambda part: self._deform(part, lambda columns: self._fit_response @ columns, self._step2.solve)
        if handles.ndim != 3 or len(handles) <= DEFORM_CHUNK_FRAMES:
            return one(handles)
        chunks = [handles[start:start + DEFORM_CHUNK_FRAMES] for start in range(0, len(handles), DEFORM_CHUNK_FRAMES)]
        with ThreadPoolExecutor(2) as pool:
            return np.concatenate(list(pool.map(one, chunks)))

    def deform_resolving(self, handles: np.ndarray) -> np.ndarray:
        """The same two steps solved from scratch by SciPy (``spsolve``, no reused factorisation): the benchmark
        baseline, what a deformer costs that re-solves its sparse systems every frame."""
        from scipy.sparse.linalg import spsolve

        (n1, *step1), (n2, *step2) = self._matrices
        step1_matrix = _triplets_to_csr(*step1, (n1, n1)).scipy().tocsc()
        step2_matrix = _triplets_to_csr(*step2, (n2, n2)).scipy().tocsc()

        def fit(columns: np.ndarray) -> np.ndarray:
            solved = np.asarray(spsolve(step1_matrix, self._handle_matrix2_t @ columns)).reshape(n1, -1)
            return _fit(self._rest_centered, self.triangles, solved)  # (2V,) or (2V, F)

        return self._deform(handles, fit, lambda rhs: spsolve(step2_matrix, rhs))

    def _deform(self, handles: np.ndarray, fit, solve2) -> np.ndarray:
        # fit maps handle columns (2H, F) to each triangle's unnormalised (cos, sin) of step 2a, rows (2T, F);
        # solve2 solves step 2b's (V, V) system for a (V, 2F) right-hand side.
        handles = np.asarray(handles, dtype=np.float64)
        single = handles.ndim == 2
        handles = handles[None] if single else handles
        frames, num_handles = handles.shape[:2]
        if num_handles != self.handle_matrix.shape[0]:
            raise AnimationError(f"ARAP: expected {self.handle_matrix.shape[0]} handles, got {num_handles}")
        handles = handles + self._handle_offsets[None]
        num_vertices, num_triangles = len(self.vertices), len(self.triangles)
        # Steps 1 and 2a: each triangle's best similarity from rest to the step-1 shape, scaled to a rotation.
        cos_sin = np.asarray(fit(handles.reshape(frames, -1).T)).reshape(2, num_triangles, frames)
        norm = np.maximum(np.hypot(cos_sin[0], cos_sin[1]), 1e-12)
        cos_sin /= norm[None]
        if self._follow is not None:
            followers, first, second, rest_angle, moment, max_stretch = self._follow
            line = handles[:, second] - handles[:, first]  # (F, 2)
            turn = np.arctan2(line[:, 1], line[:, 0]) - rest_angle
            scale = np.clip(norm[followers] / moment[:, None], 1.0, max_stretch)  # (N, F)
            cos_sin[0, followers] = scale * np.cos(turn)[None]
            cos_sin[1, followers] = scale * np.sin(turn)[None]
        # Step 2b: edges towards the rotated rest triangles' edges, handles as before; x and y of all frames at once.
        rhs_edges = (self._rotation_rhs @ cos_sin.reshape(2 * num_triangles, frames)).reshape(2, num_vertices, frames)
        handle_columns = self._handle_matrix_t @ handles.transpose(1, 2, 0).reshape(num_handles, 2 * frames)
        rhs2 = rhs_edges.transpose(1, 0, 2).reshape(num_vertices, 2 * frames) + handle_columns  # (V, 2F): x, y
        solved = np.asarray(solve2(rhs2)).reshape(num_vertices, 2, frames).transpose(2, 0, 1)
        return solved[0] if single else solved


def _fit(rest_centered: np.ndarray, triangles: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """``(2T, m)``: rows ``t`` give sum_k rest_k . p_k and rows ``T + t`` sum_k rest_k x p_k over triangle t's
    corners, for each of the ``m`` columns of ``positions`` (``(2V, m)``, x and y interleaved): the unnormalised
    cosine and sine of each triangle's best rotation onto that shape."""
    positions = positions.reshape(positions.shape[0], -1)
    px, py = positions[0::2][triangles], positions[1::2][triangles]  # (T, 3, m)
    rest_x, rest_y = rest_centered[..., 0:1], rest_centered[..., 1:2]  # (T, 3, 1)
    cos = (rest_x * px + rest_y * py).sum(axis=1)
    sin = (rest_x * py - rest_y * px).sum(axis=1)
    return np.concatenate([cos, sin])


def _rotation_rhs_matrix(triangles: np.ndarray, rest_centered: np.ndarray, num_vertices: int) -> Csr:
    """``(2V, 2T)``: for a triangle's (cos, sin) stacked ``[cos; sin]``, rows ``:V`` give E^T @ (the x components of
    the rest edges rotated by them) and rows ``V:`` E^T @ (their y components); E's rows are the edges 0-1, 1-2, 2-0
    of every triangle, +1 at the first vertex and -1 at the second."""
    num_triangles = len(triangles)
    rows, cols, values = [], [], []
    t = np.arange(num_triangles)
    for i, j in ((0, 1), (1, 2), (2, 0)):
        ex, ey = (rest_centered[:, i] - rest_centered[:, j]).T
        for vertex, sign in ((triangles[:, i], 1.0), (triangles[:, j], -1.0)):
            # rotated x = cos ex - sin ey; rotated y = sin ex + cos ey
            rows += [vertex, vertex, num_vertices + vertex, num_vertices + vertex]
            cols += [t, num_triangles + t, num_triangles + t, t]
            values += [sign * ex, -sign * ey, sign * ex, sign * ey]
    return _triplets_to_csr(np.concatenate(rows), np.concatenate(cols), np.concatenate(values),
                            (2 * num_vertices, 2 * num_triangles))


def _similarity_rows(vertices: np.ndarray, triangles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Step 1's ``(6T, 2V)`` matrix S as its rows' five entries (columns and values, ``(6T, 5)`` each): for each
    triangle and each of its vertices, the residual between that vertex and where the other two place it by the rest
    triangle's local coordinates (Igarashi et al. 2005, eq. 1); columns interleave x and y."""
    cols, values = [], []
    for role in range(3):
        i0, i1, i2 = triangles[:, role], triangles[:, (role + 1) % 3], triangles[:, (role + 2) % 3]
        d = vertices[i1] - vertices[i0]
        e = vertices[i2] - vertices[i0]
        length_sq = np.maximum((d**2).sum(axis=1), 1e-12)
        x = (e * d).sum(axis=1) / length_sq
        y = (e[:, 0] * d[:, 1] - e[:, 1] * d[:, 0]) / length_sq  # e . R90 d with R90 (dx, dy) = (dy, -dx)
        one = np.ones(len(triangles))
        cols.append(np.stack([2 * i2, 2 * i0, 2 * i1, 2 * i1 + 1, 2 * i0 + 1], axis=1))  # the x residual
        values.append(np.stack([one, -(1 - x), -x, -y, y], axis=1))
        cols.append(np.stack([2 * i2 + 1, 2 * i0 + 1, 2 * i1 + 1, 2 * i1, 2 * i0], axis=1))  # the y residual
        values.append(np.stack([one, -(1 - x), -x, y, -y], axis=1))
    return np.concatenate(cols), np.concatenate(values)


def _barycentric_weights(vertices: np.ndarray, triangles: np.ndarray, points: np.ndarray
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Each point's triangle corners and barycentric weights (``(P, 3)`` each): of the triangle containing it, or the
    closest triangle's clamped weights when the point lies outside the mesh, as a joint drawn just off the figure
    may."""
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    corners, weights_out = np.zeros((len(points), 3), np.int64), np.zeros((len(points), 3))
    for index, point in enumerate(points):
        v0, v1, v2 = b - a, c - a, point[None] - a
        d00, d01, d11 = (v0 * v0).sum(1), (v0 * v1).sum(1), (v1 * v1).sum(1)
        d20, d21 = (v2 * v0).sum(1), (v2 * v1).sum(1)
        denominator = np.where(np.abs(d00 * d11 - d01**2) < 1e-12, 1e-12, d00 * d11 - d01**2)
        beta = (d11 * d20 - d01 * d21) / denominator
        gamma = (d00 * d21 - d01 * d20) / denominator
        weights = np.stack([1 - beta - gamma, beta, gamma], axis=1)
        clamped = np.clip(weights, 0.0, None)
        clamped /= np.maximum(clamped.sum(axis=1, keepdims=True), 1e-12)
        projected = clamped[:, :1] * a + clamped[:, 1:2] * b + clamped[:, 2:] * c
        best = int(np.argmin(((projected - point) ** 2).sum(axis=1)))
        corners[index], weights_out[index] = triangles[best], clamped[best]
    return corners, weights_out
