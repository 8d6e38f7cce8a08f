import math

import torch

from rigless_train import articulation as art


def _rotation(axis, angle):
    axis = torch.tensor(axis, dtype=torch.float64)
    q = torch.cat([torch.tensor([math.cos(angle / 2)]), math.sin(angle / 2) * axis / axis.norm()])
    return art.quaternion_to_matrix(q)


def _fit(rest, posed, labels, k):
    n = rest.shape[0]
    batch = torch.zeros(n, dtype=torch.long)
    h = art.part_weights(torch.nn.functional.one_hot(labels, k).to(rest.dtype), batch, 1, 1e-8)
    t, centres = art.analytic_transforms(rest, posed, h, labels, batch, [0, n])
    return t[0], centres[0]


def test_kabsch_recovers_known_rotation_and_translation():
    torch.manual_seed(0)
    rest = torch.randn(50, 3, dtype=torch.float64)
    r = _rotation([1.0, 2.0, -0.5], 2.5)
    shift = torch.tensor([0.3, -0.2, 0.1], dtype=torch.float64)
    posed = rest @ r.T + shift
    labels = torch.zeros(50, dtype=torch.long)
    t, centres = _fit(rest, posed, labels, 1)
    assert torch.allclose(art.quaternion_to_matrix(t[0, 3:]), r, atol=1e-9)
    assert torch.allclose(t[0, :3], posed.mean(0) - rest.mean(0), atol=1e-9)
    assert t[0, 3] >= 0  # canonical sign


def test_kabsch_never_returns_a_reflection():
    torch.manual_seed(1)
    rest = torch.randn(40, 3)
    mirrored = rest * torch.tensor([-1.0, 1, 1])  # best orthogonal fit is a reflection
    labels = torch.zeros(40, dtype=torch.long)
    batch = torch.zeros(40, dtype=torch.long)
    c = rest.mean(0).reshape(1, 1, 3)
    rot = art.kabsch_rotations(rest, mirrored, c, mirrored.mean(0).reshape(1, 1, 3), labels, batch, 1, 1)
    assert torch.allclose(torch.linalg.det(rot.double()), torch.ones(1, 1, dtype=torch.float64), atol=1e-5)


def test_small_or_degenerate_parts_get_identity():
    rest = torch.tensor([[0.0, 0, 0], [1, 0, 0], [0, 0, 0], [0, 1, 0], [0, 2, 0], [0, 3, 0]])
    r = _rotation([0.0, 0, 1], 1.0).float()
    posed = rest @ r.T
    labels = torch.tensor([0, 0, 1, 1, 1, 1])  # part 0: 2 vertices; part 1: collinear; part 2: empty
    t, _ = _fit(rest, posed, labels, 3)
    identity = torch.tensor([1.0, 0, 0, 0])
    for k in range(3):
        assert torch.allclose(t[k, 3:], identity)


def test_quaternion_matrix_round_trip_and_product():
    torch.manual_seed(2)
    q = torch.randn(100, 4, dtype=torch.float64)
    q = q / q.norm(dim=1, keepdim=True)
    q = torch.where(q[:, :1] < 0, -q, q)
    assert torch.allclose(art.matrix_to_quaternion(art.quaternion_to_matrix(q)), q, atol=1e-12)
    a, b = q[:50], q[50:]
    assert torch.allclose(
        art.quaternion_to_matrix(art.quaternion_multiply(a, b)),
        art.quaternion_to_matrix(a) @ art.quaternion_to_matrix(b), atol=1e-12)


def test_lbs_identity_returns_rest_and_matches_reference():
    torch.manual_seed(3)
    rest = torch.randn(30, 3)
    w = torch.softmax(torch.randn(30, 5), dim=1)
    centres = torch.randn(1, 5, 3)
    eye = torch.eye(3).expand(1, 5, 3, 3)
    out = art.linear_blend_skinning(rest, w, centres, eye, torch.zeros(1, 5, 3), [0, 30])
    assert torch.allclose(out, rest, atol=1e-6)
    q = torch.randn(1, 5, 4)
    rot, trans = art.quaternion_to_matrix(q), torch.randn(1, 5, 3)
    fast = art.linear_blend_skinning(rest, w, centres, rot, trans, [0, 30])
    ref = art.linear_blend_skinning_reference(rest, w, centres[0], rot[0], trans[0])
    assert torch.allclose(fast, ref, atol=1e-5)


def test_farthest_point_sampling_spreads_out():
    pts = torch.tensor([[0.0, 0, 0], [0.01, 0, 0], [1, 0, 0], [0, 1, 0]])
    idx = art.farthest_point_sampling(pts, 3)
    assert sorted(idx.tolist()) == [0, 2, 3]
