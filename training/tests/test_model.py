import dataclasses

import torch

from conftest import TINY
from rigless_train.config import PAPER
from rigless_train.data_types import collate
from rigless_train.graph import collate_graphs, reference_one_ring_edges
from rigless_train.model import (
    EdgeConv,
    PoseTransferModel,
    max_over_incoming,
    max_over_incoming_reference,
    num_parameters,
)


def _batch(dataset):
    """Two samples whose targets (and sources) have different vertex counts."""
    first = dataset.sample(0, 7)
    for i in range(1, 50):
        other = dataset.sample(i, 7)
        if (other.target.num_vertices != first.target.num_vertices
                and other.source.num_vertices != first.source.num_vertices):
            return collate([first, other], "cpu"), other
    raise AssertionError("synthetic data has no two differently sized characters")


def test_paper_widths_have_about_1_15m_parameters():
    assert 1_100_000 < num_parameters(PoseTransferModel(PAPER)) < 1_200_000


def test_forward_on_two_meshes_of_different_sizes(tiny_dataset):
    torch.manual_seed(0)
    b, second = _batch(tiny_dataset)
    sizes = [c.num_vertices for c in b.target.characters]
    assert sizes[0] != sizes[1]
    model = PoseTransferModel(TINY)
    src = model.encode_rest(b.source.graph)
    tgt = model.encode_rest(b.target.graph)
    result = model.transfer(src, b.source_posed, tgt)
    k = TINY.num_parts
    assert tgt.weights.shape == (sum(sizes), k)
    assert torch.allclose(tgt.weights.sum(1), torch.ones(sum(sizes)))
    assert tgt.codes.shape == (2, k, TINY.part_code_width)
    assert result.source_transforms.shape == result.transforms.shape == (2, k, 7)
    assert result.vertices.shape == (sum(sizes), 3)
    assert torch.allclose(result.transforms[..., 3:].norm(dim=-1), torch.ones(2, k))
    # Each mesh of the batch is independent of the other in eval mode.
    model.eval()
    both = model(b.source.graph, b.source_posed, b.target.graph).vertices
    one = collate([second], "cpu")
    alone = model(one.source.graph, one.source_posed, one.target.graph).vertices
    assert torch.allclose(both[sizes[0]:], alone, atol=1e-5)


def test_edgeconv_split_equals_naive_per_edge_formula(tiny_dataset):
    torch.manual_seed(1)
    b, second = _batch(tiny_dataset)
    g = b.source.graph
    conv = EdgeConv(6, 16, TINY)
    for mode in (True, False):
        conv.train(mode)
        fast = conv(g.x, g.edge_index, g.in_degree)
        ref = conv.forward_reference(g.x, g.edge_index)
        assert torch.allclose(fast, ref, atol=1e-5), mode


def test_max_aggregation_gradient_matches_reference_and_splits_ties():
    torch.manual_seed(2)
    receivers = torch.tensor([0, 0, 0, 1, 1, 2])
    degree = torch.tensor([3, 2, 1])
    m = torch.randn(6, 4, requires_grad=True)
    m_ref = m.detach().clone().requires_grad_()
    g = torch.randn(3, 4)
    out = max_over_incoming(m, receivers, degree)
    ref = max_over_incoming_reference(m_ref, receivers, 3)
    assert torch.equal(out, ref)
    out.backward(g)
    ref.backward(g)
    assert torch.equal(m.grad, m_ref.grad)
    tied = torch.tensor([[1.0], [1.0], [0.0], [2.0], [3.0], [-1.0]], requires_grad=True)
    max_over_incoming(tied, receivers, degree).backward(torch.tensor([[6.0], [5.0], [4.0]]))
    assert tied.grad.squeeze(1).tolist() == [3.0, 3.0, 0.0, 0.0, 5.0, 4.0]


def test_untrained_residual_model_equals_analytic_baseline(tiny_dataset):
    torch.manual_seed(3)
    b, second = _batch(tiny_dataset)
    model = PoseTransferModel(TINY).eval()
    src = model.encode_rest(b.source.graph)
    tgt = model.encode_rest(b.target.graph)
    result = model.transfer(src, b.source_posed, tgt)
    assert torch.equal(result.transforms, result.source_transforms)
    assert torch.equal(result.vertices, model.apply_transforms(tgt, result.source_transforms))
    direct = PoseTransferModel(dataclasses.replace(TINY, decoder_residual=False)).eval()
    assert direct.decoder.lin3.weight.abs().sum() > 0


def test_same_pose_on_same_mesh_reproduces_it_with_analytic_transforms(tiny_dataset):
    # Source = target = rest: T^s is the identity, so the output is the rest mesh.
    _, char, _, _ = tiny_dataset.character(0)
    g = collate_graphs([char.rest], [char.faces], [reference_one_ring_edges(char.faces, char.num_vertices)])
    model = PoseTransferModel(TINY).eval()
    with torch.no_grad():
        out = model(g, g, g)
    assert torch.allclose(out.vertices, char.rest, atol=1e-5)
