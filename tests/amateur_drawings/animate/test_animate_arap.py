"""ARAP's linear algebra: the C extension's envelope Cholesky and sparse product (``_solve.c``) against SciPy's
SuperLU path (arap.py without the extension) and numpy's dense solve, and the extension's input checks."""

from __future__ import annotations

import numpy as np
import pytest

from amateur_drawings.animate import arap
from amateur_drawings.animate.character import load_character
from amateur_drawings.animate.errors import AnimationError
from amateur_drawings.animate.mesh import build_mesh
from amateur_drawings.animate.native import solve as native_solve

pytestmark = pytest.mark.skipif(native_solve is None, reason="the _solve extension is not built")


def _random_spd(n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A sparse symmetric positive definite matrix as triplets (a ring with chords, diagonally dominant) and dense."""
    rng = np.random.default_rng(seed)
    edges = [(i, (i + 1) % n) for i in range(n)] + [(int(a), int(b)) for a, b in rng.integers(0, n, (n // 3, 2))
                                                    if a != b]
    rows, cols, values = [], [], []
    for a, b in edges:
        w = float(rng.uniform(0.1, 1.0))
        rows += [a, b, a, b]
        cols += [a, b, b, a]
        values += [w, w, -w, -w]
    rows += list(range(n))
    cols += list(range(n))
    values += list(rng.uniform(0.01, 0.1, n))
    dense = np.zeros((n, n))
    np.add.at(dense, (rows, cols), values)
    return np.array(rows), np.array(cols), np.array(values), dense


def test_the_envelope_cholesky_solves_as_numpy_does(monkeypatch):
    rows, cols, values, dense = _random_spd(90, 0)
    rhs = np.random.default_rng(1).normal(size=(90, 7))
    expected = np.linalg.solve(dense, rhs)
    order = arap.reverse_cuthill_mckee(90, rows, cols)
    assert sorted(order.tolist()) == list(range(90))
    system = arap.SpdSystem(90, rows, cols, values, order)
    assert system.envelope_entries < 90 * 91 // 2
    np.testing.assert_allclose(system.solve(rhs), expected, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(system.solve(rhs[:, 0]), expected[:, 0], rtol=1e-9, atol=1e-9)
    # Any order gives the same solution; the natural one too.
    np.testing.assert_allclose(arap.SpdSystem(90, rows, cols, values, np.arange(90)).solve(rhs), expected,
                               rtol=1e-9, atol=1e-9)
    monkeypatch.setattr(arap, "native_solve", None)  # SciPy's SuperLU
    np.testing.assert_allclose(arap.SpdSystem(90, rows, cols, values, order).solve(rhs), expected, rtol=1e-9,
                               atol=1e-9)


def test_a_clip_deformed_in_chunks_on_two_threads_is_each_frame_deformed_alone(sample_data_dir):
    """deform() takes a long clip DEFORM_CHUNK_FRAMES frames at a time on two threads: every frame as if alone."""
    character = load_character(sample_data_dir / "characters" / "char2")
    mesh = build_mesh(character.mask, character.skeleton, target_vertices=300)
    deformer = arap.ArapDeformer(mesh.vertices, mesh.triangles, character.skeleton.positions)
    frames = 2 * arap.DEFORM_CHUNK_FRAMES + 5  # two whole chunks and a short one
    rng = np.random.default_rng(4)
    handles = character.skeleton.positions[None] + rng.normal(scale=8.0, size=(frames, *character.skeleton.positions.shape))
    together = deformer.deform(handles)
    assert together.shape == (frames, len(mesh.vertices), 2)
    alone = np.stack([deformer.deform(h) for h in handles])
    np.testing.assert_allclose(together, alone, rtol=0, atol=1e-9)


def test_the_c_sparse_product_is_scipys():
    rng = np.random.default_rng(2)
    rows, cols = rng.integers(0, 40, 300), rng.integers(0, 25, 300)
    matrix = arap._triplets_to_csr(rows, cols, rng.normal(size=300), (40, 25))
    dense = rng.normal(size=(25, 9))
    np.testing.assert_allclose(matrix @ dense, matrix.scipy() @ dense, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(matrix @ dense[:, 0], matrix.scipy() @ dense[:, 0], rtol=1e-12, atol=1e-12)


def test_the_deformer_is_the_same_with_and_without_the_extension(monkeypatch, sample_data_dir):
    character = load_character(sample_data_dir / "characters" / "char1")
    mesh = build_mesh(character.mask, character.skeleton, target_vertices=400)
    handles = character.skeleton.positions
    rng = np.random.default_rng(3)
    moved = handles[None] + rng.normal(scale=15.0, size=(4,) + handles.shape)
    ours = arap.ArapDeformer(mesh.vertices, mesh.triangles, handles)
    assert ours._step1.envelope_entries > 0
    monkeypatch.setattr(arap, "native_solve", None)
    theirs = arap.ArapDeformer(mesh.vertices, mesh.triangles, handles)
    assert theirs._step1.envelope_entries == 0
    np.testing.assert_allclose(ours.deform(moved), theirs.deform(moved), atol=1e-6)
    np.testing.assert_allclose(ours.deform(handles), mesh.vertices, atol=1e-6)  # the rest pose stays at rest


@pytest.mark.parametrize("extension", [True, False])
def test_a_mesh_piece_without_a_handle_is_refused(monkeypatch, extension):
    if not extension:
        monkeypatch.setattr(arap, "native_solve", None)
    vertices = np.array([[0, 0], [10, 0], [0, 10], [100, 100], [110, 100], [100, 110]], float)
    triangles = np.array([[0, 1, 2], [3, 4, 5]])
    with pytest.raises(AnimationError, match="singular"):
        arap.ArapDeformer(vertices, triangles, np.array([[2.0, 2.0], [5.0, 1.0]]))


def test_the_extension_checks_its_buffers():
    first, offsets = np.array([0, 0, 1], np.int64), np.array([0, 1, 3, 5], np.int64)
    envelope = np.array([4.0, 1.0, 4.0, 1.0, 4.0])
    native_solve.envelope_factor(first, offsets, envelope)  # a valid tridiagonal matrix
    with pytest.raises(ValueError, match="first column or length"):
        native_solve.envelope_factor(np.array([0, 0, 2], np.int64), offsets, envelope.copy())
    with pytest.raises(ValueError, match="offsets must start at 0"):
        native_solve.envelope_factor(first, np.array([1, 1, 3, 5], np.int64), envelope.copy())
    with pytest.raises(ValueError, match="positive definite"):
        native_solve.envelope_factor(first, offsets, np.array([1.0, 2.0, 1.0, 0.0, 1.0]))
    with pytest.raises(ValueError, match="bytes"):
        native_solve.envelope_solve(first, offsets, envelope, np.zeros(5), 2)
    indptr, indices, data = np.array([0, 1, 2], np.int64), np.array([0, 3], np.int64), np.ones(2)
    with pytest.raises(ValueError, match="column index 3"):
        native_solve.csr_matmul(indptr, indices, data, np.zeros((3, 2)), 2, np.zeros((2, 2)))
    with pytest.raises(ValueError, match="must not decrease"):
        native_solve.csr_matmul(np.array([0, 2, 1], np.int64), indices, data, np.zeros((4, 2)), 2, np.zeros((2, 2)))
