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


def test_diffuse_weights_averages_over_incoming_edges_and_stays_on_the_simplex():
    # A path 0-1-2 with self-loops, edges sorted by receiver (GraphBatch order).
    edges = torch.tensor([[0, 1, 0, 1, 2, 1, 2], [0, 0, 1, 1, 1, 2, 2]])
    in_degree = torch.bincount(edges[1])
    w = torch.tensor([[1.0, 0.0], [0.0, 1.0], [0.0, 1.0]])
    once = art.diffuse_weights(w, edges, in_degree, 1)
    torch.testing.assert_close(once[0], torch.tensor([0.5, 0.5]))
    torch.testing.assert_close(once[1], torch.tensor([1 / 3, 2 / 3]))
    torch.testing.assert_close(art.diffuse_weights(w, edges, in_degree, 5).sum(1), torch.ones(3))
    assert torch.equal(art.diffuse_weights(w, edges, in_degree, 0), w)


def test_absent_parts_follow_their_nearest_present_ancestor():
    # Parts: 0 pelvis, 1 tail_1 (child of 0), 2 tail_2 (child of 1); the source has only 0.
    transforms = torch.zeros(1, 3, 7)
    transforms[..., 3] = 1.0
    angle = torch.tensor(0.4)
    transforms[0, 0] = torch.tensor([0.1, 0.0, 0.2, torch.cos(angle / 2), 0, torch.sin(angle / 2), 0])
    transforms[0, 2, :3] = 5.0  # what a fit of a part the source lacks would be: meaningless
    centres = torch.tensor([[[0.0, 0.5, 0.0], [0.0, 0.5, -0.3], [0.0, 0.4, -0.6]]])
    present = torch.tensor([[True, False, False]])
    out = art.attach_absent_parts(transforms, present, [-1, 0, 1], centres)
    rot, trans = art.transforms_to_rt(out)
    rot0, trans0 = art.transforms_to_rt(transforms[:, :1])
    p = torch.tensor([0.05, 0.45, -0.5])
    for k in (1, 2):
        by_part = rot[0, k] @ (p - centres[0, k]) + centres[0, k] + trans[0, k]
        by_pelvis = rot0[0, 0] @ (p - centres[0, 0]) + centres[0, 0] + trans0[0, 0]
        torch.testing.assert_close(by_part, by_pelvis)
    assert art.present_parts(torch.tensor([0, 0, 0, 1, 2, 2, 2]), 3, [0, 7]).tolist() == [[True, False, True]]
