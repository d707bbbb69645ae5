"""As-rigid-as-possible shape manipulation (Igarashi, Moscovich and Hughes 2005), the paper's mesh deformer.

The two-step method: (1) a similarity-invariant fit of every triangle to the handle positions (one sparse linear
solve), (2a) each triangle's best similarity to its step-1 shape, scaled to a rotation, (2b) a second sparse solve
that pulls the mesh's edges towards those rotated rest triangles. Both system matrices depend only on the rest mesh
and where the handles sit in it, so they are built and LU-factorised once per character (``scipy.sparse.linalg.splu``).
Step 1's solution is linear in the handles and step 2a reads it only through two sums per triangle, so both fold
into one dense ``(2T, 2H)`` matrix built at set-up; step 2b's right-hand side is linear in the per-triangle
rotations, one sparse product. A frame costs a small dense product, a normalisation, a sparse product and two
back-substitutions (the x and y columns). Handles are soft constraints of weight
``handle_weight`` (squared in the normal equations), placed by barycentric coordinates in their rest triangle, so
joints need not be mesh vertices.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sparse
from scipy.sparse.linalg import splu, spsolve

from amateur_drawings.animate.errors import AnimationError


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
        num_vertices = len(self.vertices)
        #: ``(H, V)`` sparse barycentric weights: handle h's position is ``handle_matrix[h] @ vertices``.
        self.handle_matrix = _barycentric_matrix(self.vertices, self.triangles, handles_rest)
        # A joint just outside the figure is tied to its closest mesh point; this offset keeps the rest pose at rest.
        self._handle_offsets = self.handle_matrix @ self.vertices - handles_rest
        step1 = _similarity_matrix(self.vertices, self.triangles)
        handle_matrix2 = sparse.kron(self.handle_matrix, sparse.identity(2), format="csr")  # interleaved x, y
        weight_sq = self.handle_weight**2
        self._handle_matrix2_t = (weight_sq * handle_matrix2.T).tocsr()
        self._handle_matrix_t = (weight_sq * self.handle_matrix.T).tocsr()
        #: Normal matrices of step 1 (``(2V, 2V)``, interleaved x, y) and step 2 (``(V, V)``, x and y separately).
        self.step1_matrix = (step1.T @ step1 + weight_sq * handle_matrix2.T @ handle_matrix2).tocsc()
        edges = np.concatenate([self.triangles[:, [0, 1]], self.triangles[:, [1, 2]], self.triangles[:, [2, 0]]])
        rows = np.repeat(np.arange(len(edges)), 2)
        values = np.tile([1.0, -1.0], len(edges))
        self._edge_matrix = sparse.csr_matrix((values, (rows, edges.ravel())), shape=(len(edges), num_vertices))
        self._edge_matrix_t = self._edge_matrix.T.tocsr()
        self.step2_matrix = (self._edge_matrix.T @ self._edge_matrix
                             + weight_sq * self.handle_matrix.T @ self.handle_matrix).tocsc()
        try:
            # Symmetric positive definite: a minimum-degree ordering on A + A^T fills in a quarter less than COLAMD,
            # which makes the 2H set-up back-substitutions below about 1.6x faster.
            self._step1 = splu(self.step1_matrix, permc_spec="MMD_AT_PLUS_A", options={"SymmetricMode": True})
            self._step2 = splu(self.step2_matrix)
        except RuntimeError as error:  # singular: a mesh piece without a handle
            raise AnimationError(
                f"ARAP: the system is singular ({error}); is every mesh piece reached by a joint?"
            ) from None
        # Step 1's right-hand side is linear in the handles alone, so its solution is too: back-substitute the 2H
        # handle columns once here and a frame's step 1 becomes one small dense product.
        self._step1_response = _column_solver(self._step1)(self._handle_matrix2_t.toarray())  # (2V, 2H)
        rest = self.vertices[self.triangles]  # (T, 3, 2)
        self._rest_centered = rest - rest.mean(axis=1, keepdims=True)
        # Step 2a's fit reads the step-1 shape through two sums per triangle, linear in the step-1 positions
        # (the rest triangle is centred, so the current centroid cancels): cos ~ sum_k rest_k . p_k and
        # sin ~ sum_k rest_k x p_k. Composed with step 1's response they become (T, 2H) dense maps of the handles.
        self._fit_matrix = _fit_matrix(self._rest_centered, self.triangles, num_vertices)  # (2T, 2V)
        self._fit_response = np.asarray(self._fit_matrix @ self._step1_response)  # (2T, 2H)
        # Step 2b's edge targets are the rest edges rotated by each triangle's (cos, sin), so E^T @ targets is
        # linear in (cos, sin) too: one (2V, 2T) sparse matrix gives the x and y right-hand sides.
        self._rotation_rhs = _rotation_rhs_matrix(self._edge_matrix_t, self._rest_centered)
        self._follow = None
        if follow is not None and len(follow[0]):
            followers, first, second = np.asarray(follow[0], dtype=np.int64), int(follow[1]), int(follow[2])
            line = handles_rest[second] - handles_rest[first]
            # A triangle's unnormalised fit is its similarity's scale times its rest second moment.
            moment = (self._rest_centered[followers] ** 2).sum(axis=(1, 2))
            self._follow = (followers, first, second, float(np.arctan2(line[1], line[0])), moment,
                            float(max_stretch))

    def deform(self, handles: np.ndarray) -> np.ndarray:
        """``(V, 2)`` vertex positions for handle positions ``(H, 2)``, or ``(F, V, 2)`` for ``(F, H, 2)``."""
        return self._deform(handles, lambda columns: self._fit_response @ columns, _column_solver(self._step2))

    def deform_resolving(self, handles: np.ndarray) -> np.ndarray:
        """The same two steps solved from scratch (``spsolve``, no reused factorisation): the benchmark baseline,
        what a deformer costs that re-solves its sparse systems every frame."""
        def fit(columns: np.ndarray) -> np.ndarray:
            step1 = spsolve(self.step1_matrix, self._handle_matrix2_t @ columns)  # (2V,) or (2V, F)
            return self._fit_matrix @ np.asarray(step1).reshape(len(self.step1_matrix.indptr) - 1, -1)

        return self._deform(handles, fit, lambda rhs: spsolve(self.step2_matrix, rhs))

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


def _fit_matrix(rest_centered: np.ndarray, triangles: np.ndarray, num_vertices: int) -> sparse.csr_matrix:
    """``(2T, 2V)``: rows ``t`` give sum_k rest_k . p_k and rows ``T + t`` sum_k rest_k x p_k over triangle t's
    corners (p interleaved x, y), the unnormalised cosine and sine of its best rotation onto the current shape."""
    num_triangles = len(triangles)
    t = np.repeat(np.arange(num_triangles), 3)
    x_cols, y_cols = 2 * triangles.ravel(), 2 * triangles.ravel() + 1
    rest_x, rest_y = rest_centered[..., 0].ravel(), rest_centered[..., 1].ravel()
    rows = np.concatenate([t, t, num_triangles + t, num_triangles + t])
    cols = np.concatenate([x_cols, y_cols, y_cols, x_cols])
    values = np.concatenate([rest_x, rest_y, rest_x, -rest_y])
    return sparse.csr_matrix((values, (rows, cols)), shape=(2 * num_triangles, 2 * num_vertices))


def _rotation_rhs_matrix(edge_matrix_t: sparse.csr_matrix, rest_centered: np.ndarray) -> sparse.csr_matrix:
    """``(2V, 2T)``: for a triangle's (cos, sin) stacked ``[cos; sin]``, rows ``:V`` give E^T @ (the x components of
    the rest edges rotated by them) and rows ``V:`` E^T @ (their y components); edges ordered as E's rows
    (corners 0-1, 1-2, 2-0 of every triangle)."""
    rest_edges = np.concatenate([rest_centered[:, 0] - rest_centered[:, 1], rest_centered[:, 1] - rest_centered[:, 2],
                                 rest_centered[:, 2] - rest_centered[:, 0]])  # (3T, 2)
    num_triangles = len(rest_centered)
    replicate = sparse.csr_matrix((np.ones(3 * num_triangles), (np.arange(3 * num_triangles),
                                                                 np.tile(np.arange(num_triangles), 3))),
                                  shape=(3 * num_triangles, num_triangles))
    ex, ey = sparse.diags(rest_edges[:, 0]), sparse.diags(rest_edges[:, 1])
    # rotated x = cos ex - sin ey; rotated y = sin ex + cos ey
    x_part = sparse.hstack([edge_matrix_t @ ex @ replicate, -(edge_matrix_t @ ey @ replicate)])
    y_part = sparse.hstack([edge_matrix_t @ ey @ replicate, edge_matrix_t @ ex @ replicate])
    return sparse.vstack([x_part, y_part]).tocsr()


def _column_solver(factor):
    """Back-substitute column by column: SuperLU's own many-column solve is several times slower per column."""
    def solve(rhs: np.ndarray) -> np.ndarray:
        rhs = np.asarray(rhs, dtype=np.float64)
        if rhs.ndim == 1:
            return factor.solve(rhs)
        out = np.empty_like(rhs)
        for column in range(rhs.shape[1]):
            out[:, column] = factor.solve(np.ascontiguousarray(rhs[:, column]))
        return out
    return solve


def _similarity_matrix(vertices: np.ndarray, triangles: np.ndarray) -> sparse.csr_matrix:
    """Step 1's ``(6T, 2V)`` matrix: for each triangle and each vertex, the residual between that vertex and where
    the other two place it by the rest triangle's local coordinates (Igarashi et al. 2005, eq. 1)."""
    rows, cols, values = [], [], []
    num_triangles = len(triangles)
    for role in range(3):
        i0, i1, i2 = triangles[:, role], triangles[:, (role + 1) % 3], triangles[:, (role + 2) % 3]
        d = vertices[i1] - vertices[i0]
        e = vertices[i2] - vertices[i0]
        length_sq = np.maximum((d**2).sum(axis=1), 1e-12)
        x = (e * d).sum(axis=1) / length_sq
        y = (e[:, 0] * d[:, 1] - e[:, 1] * d[:, 0]) / length_sq  # e . R90 d with R90 (dx, dy) = (dy, -dx)
        row_x = 2 * (role * num_triangles + np.arange(num_triangles))
        row_y = row_x + 1
        for row, entries in (
            (row_x, ((2 * i2, 1.0), (2 * i0, -(1 - x)), (2 * i1, -x), (2 * i1 + 1, -y), (2 * i0 + 1, y))),
            (row_y, ((2 * i2 + 1, 1.0), (2 * i0 + 1, -(1 - x)), (2 * i1 + 1, -x), (2 * i1, y), (2 * i0, -y))),
        ):
            for col, value in entries:
                rows.append(row)
                cols.append(col)
                values.append(np.broadcast_to(value, row.shape))
    return sparse.csr_matrix(
        (np.concatenate(values), (np.concatenate(rows), np.concatenate(cols))),
        shape=(6 * num_triangles, 2 * len(vertices)),
    )


def _barycentric_matrix(vertices: np.ndarray, triangles: np.ndarray, points: np.ndarray) -> sparse.csr_matrix:
    """``(P, V)``: each point as barycentric weights of the triangle containing it (or the closest triangle's
    clamped weights when the point lies outside the mesh, as a joint drawn just off the figure may)."""
    a, b, c = (vertices[triangles[:, k]] for k in range(3))
    rows, cols, values = [], [], []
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
        rows.extend([index] * 3)
        cols.extend(triangles[best].tolist())
        values.extend(clamped[best].tolist())
    return sparse.csr_matrix((values, (rows, cols)), shape=(len(points), len(vertices)))
