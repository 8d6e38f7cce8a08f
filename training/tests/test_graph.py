import pytest
import torch

from rigless_train.graph import (
    GraphBatch,
    collate_graphs,
    concat_graphs,
    normalise_rest,
    reference_one_ring_edges,
    reference_vertex_normals,
    split_graph,
)

# A unit tetrahedron-like pyramid with outward (counter-clockwise) faces.
VERTS = torch.tensor([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
FACES = torch.tensor([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])


def test_normals_are_unit_and_outward():
    n = reference_vertex_normals(VERTS, FACES)
    assert torch.allclose(n.norm(dim=1), torch.ones(4))
    # The apex at the origin points into the negative octant, the others away from the centroid.
    centroid = VERTS.mean(0)
    assert ((n * (VERTS - centroid)).sum(1) > 0).all()
    assert torch.allclose(n[0], -torch.ones(3) / 3**0.5, atol=1e-6)


def test_one_ring_edges_both_directions_and_self_loops():
    e = reference_one_ring_edges(FACES, 4)
    pairs = set(map(tuple, e.t().tolist()))
    assert all((i, i) in pairs for i in range(4))
    assert all((b, a) in pairs for a, b in pairs)
    assert len(pairs) == e.shape[1] == 4 + 12  # 6 undirected edges, both directions
    assert (e[1][1:] >= e[1][:-1]).all()  # sorted by receiver


def test_out_of_range_face_is_rejected():
    with pytest.raises(ValueError, match="out of range"):
        reference_one_ring_edges(torch.tensor([[0, 1, 7]]), 4)


def test_collate_offsets_batch_and_edges():
    e = reference_one_ring_edges(FACES, 4)
    g = collate_graphs([VERTS, VERTS[:3] * 2, VERTS], [FACES, FACES[:1], FACES], [e, reference_one_ring_edges(FACES[:1], 3), e])
    assert g.offsets == [0, 4, 7, 11]
    assert g.batch.tolist() == [0] * 4 + [1] * 3 + [2] * 4
    assert g.x.shape == (11, 6)
    for s in g.slices():
        inside = (g.edge_index[1] >= s.start) & (g.edge_index[1] < s.stop)
        assert ((g.edge_index[0][inside] >= s.start) & (g.edge_index[0][inside] < s.stop)).all()
    parts = split_graph(concat_graphs([g, g]), [3, 3])
    assert torch.equal(parts[1].edge_index, g.edge_index) and parts[1].offsets == g.offsets


def test_graph_rejects_unsorted_edges_and_missing_self_loops():
    x = torch.zeros(3, 6)
    with pytest.raises(ValueError, match="sorted"):
        GraphBatch(x, torch.tensor([[0, 1, 2], [2, 1, 0]]), torch.zeros(3, dtype=torch.long), [0, 3])
    with pytest.raises(ValueError, match="incoming"):
        GraphBatch(x, torch.tensor([[0, 1], [0, 1]]), torch.zeros(3, dtype=torch.long), [0, 3])


def test_normalise_rest_centres_and_scales_by_height():
    v = torch.tensor([[0.0, 2, 0], [4, 6, 2]])
    n, centre, scale = normalise_rest(v)
    assert torch.allclose(centre, torch.tensor([2.0, 4, 1])) and float(scale) == 4
    assert torch.allclose(n.max(0).values - n.min(0).values, torch.tensor([1.0, 1, 0.5]))
    with pytest.raises(ValueError, match="height"):
        normalise_rest(torch.tensor([[0.0, 1, 0], [1, 1, 1]]))
