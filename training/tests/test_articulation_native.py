"""The articulation model of the C++ core (core/skinning) agrees with rigless_train.articulation.

Training computes part centres, T^s (soft-centre translation + Kabsch) and LBS in PyTorch;
serving computes them in C++. Both sides get the same float32 inputs: a real rest mesh of the
dev set, normalised by the core, with realistic soft weights (including nearly empty and empty
parts, whose centres follow C = Σ W v / (Σ W + 1e-8) on both sides), and are called the way
model.py calls them for one mesh (batch all zeros, offsets [0, N]).
"""

from __future__ import annotations


import numpy as np
import pytest
import torch

from rigless_train import articulation as art
from requirements import require_native, require_shared

REST_MESH = "kaykit__Knight.obj"
POSED_MESHES = [
    "kaykit__Knight__Block_t1.067.obj",
    "kaykit__Knight__2H_Melee_Attack_Spin_t0.960.obj",
    "kaykit__Knight__Unarmed_Melee_Attack_Kick_t0.373.obj",
]
EPS = 1e-8  # ModelConfig.part_weight_eps == kPartWeightEpsilon

K = 40
NEAR_EMPTY = [36, 37, 38]  # columns with total weight ~1e-9
EMPTY = 39  # an all-zero column: centre at the origin, no translation
TWO_VERTEX = 35  # the argmax part of exactly two vertices: identity rotation


@pytest.fixture(scope="module")
def knight():
    """(native module, normalised rest N×3, weights N×K, {name: normalised posed N×3})."""
    n = require_native()
    dev = require_shared("eval/dev/meshes/" + REST_MESH).parents[1]
    rest, _ = n.read_mesh(str(dev / "meshes" / REST_MESH))
    centre, scale = n.compute_normalization(rest)
    rest = n.normalize(rest, centre, scale)
    posed = {}
    for name in POSED_MESHES:
        v, _ = n.read_mesh(str(dev / "posed" / name))
        assert v.shape == rest.shape, name
        posed[name] = n.normalize(v, centre, scale)
    return n, rest, _soft_weights(rest), posed


def _soft_weights(rest: np.ndarray) -> np.ndarray:
    """Softmax of -d²/(2σ²) to well-spread part centres (σ = 5% of the height: sharp, so
    argmax parts are well defined), plus near-empty, empty and two-vertex parts."""
    rng = np.random.default_rng(7)
    pts = torch.from_numpy(rest).double()
    seeds = art.farthest_point_sampling(pts, K, start=int(rng.integers(len(rest)))).numpy()
    d2 = ((rest[:, None, :].astype(np.float64) - rest[seeds][None]) ** 2).sum(-1)
    logits = -d2 / (2 * 0.05**2)
    w = np.exp(logits - logits.max(1, keepdims=True))
    w /= w.sum(1, keepdims=True)
    # Near-empty parts: a localised bump of total mass 1e-9, so their centres are
    # M/(M+ε) ≈ 0.09 of a point on the mesh (sensitive to the ε rule on both sides).
    for c in NEAR_EMPTY:
        bump = np.exp(-d2[:, rng.integers(K)] / (2 * 0.1**2))
        w[:, c] = 1e-9 * bump / bump.sum()
    w[:, EMPTY] = 0
    w[:, TWO_VERTEX] = 0
    w[rng.choice(len(rest), 2, replace=False), TWO_VERTEX] = 5.0
    w /= w.sum(1, keepdims=True)
    return w.astype(np.float32)


def _random_transforms(rng: np.random.Generator, k: int) -> np.ndarray:
    """K×7 [t, q]: rotations up to ~90°, translations up to 0.1 height; q not unit and of
    either sign (both sides normalise it)."""
    axis = rng.normal(size=(k, 3))
    axis /= np.linalg.norm(axis, axis=1, keepdims=True)
    angle = rng.uniform(0, np.pi / 2, size=(k, 1))
    q = np.concatenate([np.cos(angle / 2), np.sin(angle / 2) * axis], 1)
    q *= rng.choice([-1.0, 1.0], size=(k, 1)) * rng.uniform(0.5, 2.0, size=(k, 1))
    t = rng.uniform(-0.1, 0.1, size=(k, 3))
    return np.concatenate([t, q], 1).astype(np.float32)


def _torch_centres(rest: np.ndarray, weights: np.ndarray) -> torch.Tensor:
    """Part centres the way model.encode_rest computes them for one mesh."""
    n = len(rest)
    batch = torch.zeros(n, dtype=torch.long)
    h = art.part_weights(torch.from_numpy(weights), batch, 1, EPS)
    return art.pool_parts(h, torch.from_numpy(rest), [0, n])[0]


def _torch_lbs(rest, weights, centres, transforms) -> torch.Tensor:
    """LBS the way model.apply_transforms runs it (one mesh)."""
    rot, trans = art.transforms_to_rt(torch.from_numpy(transforms)[None])
    return art.linear_blend_skinning(
        torch.from_numpy(rest), torch.from_numpy(weights), torch.as_tensor(centres)[None],
        rot, trans, [0, len(rest)],
    )  # fmt: skip


def _torch_fit(rest, posed, weights) -> torch.Tensor:
    """T^s (K×7) the way model.transfer computes it (one mesh)."""
    n = len(rest)
    batch = torch.zeros(n, dtype=torch.long)
    w = torch.from_numpy(weights)
    h = art.part_weights(w, batch, 1, EPS)
    t_s, _ = art.analytic_transforms(
        torch.from_numpy(rest), torch.from_numpy(posed), h, w.argmax(dim=1), batch, [0, n]
    )
    return t_s[0]


def _rotations(transforms) -> np.ndarray:
    q = torch.as_tensor(np.asarray(transforms)[:, 3:], dtype=torch.float64)
    return art.quaternion_to_matrix(q).numpy()


def _assert_same_fit(native_t: np.ndarray, torch_t: np.ndarray) -> None:
    np.testing.assert_allclose(native_t[:, :3], torch_t[:, :3], atol=1e-5, rtol=0)
    np.testing.assert_allclose(_rotations(native_t), _rotations(torch_t), atol=1e-4, rtol=0)
    # Quaternions up to sign (both sides canonicalise to w >= 0; w ≈ 0 may flip).
    qn, qt = native_t[:, 3:], torch_t[:, 3:]
    diff = np.minimum(np.abs(qn - qt).max(1), np.abs(qn + qt).max(1))
    assert diff.max() < 1e-4, f"quaternions differ by {diff.max():.2e} (part {diff.argmax()})"
    np.testing.assert_allclose(np.linalg.norm(qn, axis=1), 1, atol=1e-6)
    assert (qn[:, 0] >= 0).all()


def test_part_centres_match_torch_including_near_empty_parts(knight):
    n, rest, weights, _ = knight
    mass = weights.astype(np.float64).sum(0)
    assert (mass[NEAR_EMPTY] > 5e-10).all() and (mass[NEAR_EMPTY] < 2e-9).all()
    native_c = n.part_centres(rest, weights)
    torch_c = _torch_centres(rest, weights).numpy()
    assert native_c.shape == (K, 3)
    np.testing.assert_allclose(native_c, torch_c, atol=1e-5, rtol=0)
    # The ε rule is what is compared for near-empty parts: their centre is the weighted mean
    # scaled by M/(M+ε) (~0.09), far from the unregularised mean.
    mean = (weights.T.astype(np.float64) @ rest) / mass[:, None].clip(1e-30)
    expected = mean * (mass / (mass + EPS))[:, None]
    np.testing.assert_allclose(native_c[NEAR_EMPTY], expected[NEAR_EMPTY], atol=1e-6, rtol=0)
    assert np.abs(native_c[NEAR_EMPTY] - mean[NEAR_EMPTY]).max() > 1e-2
    np.testing.assert_array_equal(native_c[EMPTY], 0)


def test_lbs_matches_torch_with_random_part_transforms(knight):
    n, rest, weights, _ = knight
    transforms = _random_transforms(np.random.default_rng(3), K)
    centres = n.part_centres(rest, weights)
    native_v = n.lbs(rest, weights, centres, transforms)
    torch_v = _torch_lbs(rest, weights, centres, transforms).numpy()
    assert native_v.shape == rest.shape
    np.testing.assert_allclose(native_v, torch_v, atol=1e-5, rtol=0)
    rot, trans = art.transforms_to_rt(torch.from_numpy(transforms))
    reference = art.linear_blend_skinning_reference(
        torch.from_numpy(rest), torch.from_numpy(weights), torch.from_numpy(centres), rot, trans
    )
    np.testing.assert_allclose(native_v, reference.numpy(), atol=1e-5, rtol=0)
    assert np.abs(native_v - rest).max() > 0.05  # the transforms actually move the mesh
    # Identity transforms reproduce the rest mesh (rows of W sum to 1).
    identity = np.zeros((K, 7), np.float32)
    identity[:, 3] = 1
    np.testing.assert_allclose(n.lbs(rest, weights, centres, identity), rest, atol=1e-5)


@pytest.mark.parametrize("k", [4, 8])
def test_lbs_topk_matches_torch_on_renormalised_topk_weights(knight, k):
    n, rest, weights, _ = knight
    transforms = _random_transforms(np.random.default_rng(4), K)
    centres = n.part_centres(rest, weights)
    # Top-k of each row, renormalised (stable sort keeps ties in part order, as TopK does).
    order = np.argsort(-weights, axis=1, kind="stable")[:, :k]
    sparse = np.zeros_like(weights)
    np.put_along_axis(sparse, order, np.take_along_axis(weights, order, 1), 1)
    sparse /= sparse.sum(1, keepdims=True)
    native_v = n.lbs_topk(rest, weights, centres, transforms, k)
    torch_v = _torch_lbs(rest, sparse, centres, transforms).numpy()
    np.testing.assert_allclose(native_v, torch_v, atol=1e-5, rtol=0)
    # Dropping the small weights moves some vertices by more than the tolerance, so the
    # comparison above tells top-k LBS from dense LBS.
    full = n.lbs(rest, weights, centres, transforms)
    assert np.abs(native_v - full).max() > 2e-5


def _check_fit(n, rest, posed, weights):
    native_t = n.fit_part_transforms(rest, posed, weights)
    torch_t = _torch_fit(rest, posed, weights).numpy()
    assert native_t.shape == (K, 7)
    _assert_same_fit(native_t, torch_t)
    # Parts with < 3 argmax vertices (near-empty, empty, two-vertex) keep the identity
    # rotation in both, while their translation is still fitted.
    counts = np.bincount(weights.argmax(1), minlength=K)
    few = np.flatnonzero(counts < 3)
    assert set(NEAR_EMPTY + [EMPTY, TWO_VERTEX]) <= set(few)
    np.testing.assert_array_equal(native_t[few, 3:], np.tile([1, 0, 0, 0], (len(few), 1)))
    np.testing.assert_array_equal(torch_t[few, 3:], np.tile([1, 0, 0, 0], (len(few), 1)))
    assert np.abs(native_t[TWO_VERTEX, :3]).max() > 1e-3
    np.testing.assert_array_equal(native_t[EMPTY, :3], 0)
    # The fit is not trivially the identity elsewhere.
    assert np.abs(native_t[counts >= 3, 3]).min() < 0.999
    return native_t


@pytest.mark.parametrize("posed_name", POSED_MESHES)
def test_fit_part_transforms_matches_torch_on_dev_poses(knight, posed_name):
    n, rest, weights, posed = knight
    _check_fit(n, rest, posed[posed_name], weights)


def test_fit_part_transforms_matches_torch_on_lbs_pose(knight):
    n, rest, weights, _ = knight
    transforms = _random_transforms(np.random.default_rng(5), K)
    posed = n.lbs(rest, weights, n.part_centres(rest, weights), transforms)
    _check_fit(n, rest, posed, weights)


def _rigid_motion(points: np.ndarray) -> np.ndarray:
    q = np.array([0.8, 0.3, -0.4, 0.2])
    r = _rotations(np.concatenate([np.zeros(3), q])[None])[0]
    return (points @ r.T + np.array([0.05, -0.02, 0.1])).astype(np.float32)


def test_degenerate_parts_get_identity_rotation_in_both():
    n = require_native()
    rng = np.random.default_rng(11)
    cloud = rng.uniform(-0.5, 0.5, size=(60, 3))
    line = np.stack([np.linspace(-0.3, 0.3, 6), np.full(6, 0.25), np.full(6, -0.125)], 1)
    point = np.tile([[0.1, 0.2, 0.3]], (4, 1))  # four coincident vertices: M ≈ 0
    rest = np.concatenate([cloud, line, point]).astype(np.float32)
    weights = np.zeros((len(rest), 4), np.float32)
    weights[:60, 0] = 1  # a well-defined part
    weights[60:66, 1] = 1  # collinear: rotation about the line undetermined
    weights[66:, 2] = 1
    weights[:, 3] = 1e-10  # near-empty, no argmax vertex
    weights /= weights.sum(1, keepdims=True)
    posed = _rigid_motion(rest)
    native_t = n.fit_part_transforms(rest, posed, weights)
    torch_t = _torch_fit(rest, posed, weights).numpy()
    np.testing.assert_allclose(native_t[:, :3], torch_t[:, :3], atol=1e-5, rtol=0)
    for t in (native_t, torch_t):
        np.testing.assert_array_equal(t[1:, 3:], np.tile([1, 0, 0, 0], (3, 1)))
    # The well-defined part recovers the motion on both sides.
    expected = _rotations(np.concatenate([np.zeros(3), [0.8, 0.3, -0.4, 0.2]])[None])[0]
    for t in (native_t, torch_t):
        np.testing.assert_allclose(_rotations(t[:1])[0], expected, atol=1e-5)


def test_tiny_part_gets_identity_rotation_in_both():
    n = require_native()
    rng = np.random.default_rng(12)
    tiny = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]) * 2e-7  # S₀ ~ 1e-13
    rest = np.concatenate([tiny, rng.uniform(-0.5, 0.5, size=(50, 3))]).astype(np.float32)
    weights = np.zeros((len(rest), 2), np.float32)
    weights[:4, 0] = 1
    weights[4:, 1] = 1
    posed = _rigid_motion(rest)
    native_t = n.fit_part_transforms(rest, posed, weights)
    torch_t = _torch_fit(rest, posed, weights).numpy()
    np.testing.assert_array_equal(torch_t[0, 3:], [1, 0, 0, 0])
    np.testing.assert_array_equal(native_t[0, 3:], torch_t[0, 3:])


def test_errors_are_value_errors_with_the_core_message():
    n = require_native()
    rest = np.zeros((5, 3), np.float32)
    weights = np.full((5, 2), 0.5, np.float32)
    centres = np.zeros((2, 3), np.float32)
    transforms = np.zeros((2, 7), np.float32)
    transforms[:, 3] = 1
    with pytest.raises(ValueError, match="skinning weights have 4 rows but the rest mesh has 5"):
        n.part_centres(rest, weights[:4])
    with pytest.raises(ValueError, match="part centres have 3"):
        n.lbs(rest, weights, np.zeros((3, 3), np.float32), transforms)
    bad = transforms.copy()
    bad[1, 4] = np.nan
    with pytest.raises(ValueError, match="part transform 1 of 2 has a non-finite value"):
        n.lbs(rest, weights, centres, bad)
    with pytest.raises(ValueError, match="part transforms must be a 2-D array with 7 columns"):
        n.lbs(rest, weights, centres, np.zeros((2, 4), np.float32))
    with pytest.raises(ValueError, match=r"top-k influences per vertex must be in \[1, 8\], got 9"):
        n.lbs_topk(rest, weights, centres, transforms, 9)
    zero_row = weights.copy()
    zero_row[3] = 0
    with pytest.raises(ValueError, match="skinning weights of vertex 3 are all zero"):
        n.lbs_topk(rest, zero_row, centres, transforms, 2)
    with pytest.raises(ValueError, match="posed frame has 4 vertices but its rest mesh has 5"):
        n.fit_part_transforms(rest, rest[:4], weights)
    with pytest.raises(ValueError, match="skinning weights have no parts"):
        n.fit_part_transforms(rest, rest, np.zeros((5, 0), np.float32))
