import math

import torch

from conftest import TINY
from rigless_train import articulation as art
from rigless_train.data_types import collate
from rigless_train.losses import (
    LossConfig,
    compute_losses,
    edge_loss,
    quaternion_l1,
    skinning_contrastive_loss,
    spread_loss,
    transformation_loss,
)
from rigless_train.model import PoseTransferModel


def test_quaternion_l1_is_sign_invariant():
    q = torch.nn.functional.normalize(torch.randn(2, 5, 4), dim=-1)
    assert float(quaternion_l1(q, -q)) == 0
    assert float(quaternion_l1(q, q.roll(1, dims=1))) > 0
    t = torch.cat([torch.randn(2, 5, 3), q], dim=-1)
    assert float(transformation_loss(t, torch.cat([t[..., :3], -q], -1), 0.5)) == 0


def test_edge_loss_is_zero_for_rigid_motion_and_positive_for_stretch():
    rest = torch.randn(10, 3)
    edges = torch.tensor([[0, 1, 2, 3], [1, 2, 3, 4]])
    r = art.quaternion_to_matrix(torch.tensor([math.cos(0.4), 0.0, math.sin(0.4), 0.0]))
    assert float(edge_loss(rest @ r.T + 1.0, rest, edges)) < 1e-5
    assert float(edge_loss(rest * 1.1, rest, edges)) > 0


def test_skinning_term_is_zero_for_identical_same_part_weights_and_penalises_mixing():
    gt = torch.zeros(6, 2)
    gt[:3, 0] = 1
    gt[3:, 1] = 1
    # Both GT parts predicted as one part with identical rows: different-part pairs cost the margin.
    same = torch.full((6, 3), 1 / 3)
    torch.manual_seed(0)
    mixed = skinning_contrastive_loss(same, [gt], [0, 6], 0.9, 1.0, 256)
    # Predicted parts equal GT parts: pairs are drawn within a part, all same-GT, KL 0.
    sharp = torch.tensor([[0.9, 0.05, 0.05]] * 3 + [[0.05, 0.9, 0.05]] * 3)
    separated = skinning_contrastive_loss(sharp, [gt], [0, 6], 0.9, 1.0, 256)
    assert float(separated) == 0 and float(mixed) > 0.3
    assert float(skinning_contrastive_loss(same, [None], [0, 6], 0.9, 1.0, 8)) == 0


def test_spread_is_zero_when_centres_cover_the_samples():
    pts = torch.randn(5, 3)
    assert float(spread_loss(pts[None], [pts])) < 1e-10
    assert float(spread_loss(pts[None, :1], [pts])) > 0


def test_all_terms_present_finite_and_differentiable(tiny_dataset):
    torch.manual_seed(0)
    b = collate([tiny_dataset.sample(i, 1) for i in range(2)], "cpu")
    model = PoseTransferModel(TINY)
    losses = compute_losses(model, b, LossConfig())
    assert set(losses) == {"reconstruction", "transformation", "cycle", "pseudo_ground_truth",
                           "skinning", "edge", "spread", "total"}
    assert all(torch.isfinite(v) for v in losses.values())
    losses["total"].backward()
    grads = [p.grad for p in model.parameters()]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    assert model.predictor.out.weight.grad.abs().sum() > 0
