"""The C++ bindings: loading, posing and preprocessing agree with the core and the references."""

from __future__ import annotations


import numpy as np
import pytest
import torch

from rigless_train.graph import reference_one_ring_edges, reference_vertex_normals
from requirements import require_native, require_shared

def test_lbs_of_clip_frame_equals_pose_at_time():
    n = require_native()
    c = n.load_character(str(require_shared() / "kaykit-adventurers/Knight.glb"))
    assert c.weights.shape == (len(c.rest_vertices), len(c.joint_names))
    clip = c.find_clip("Walking_A")
    assert clip >= 0
    t = c.clip_starts[clip] + 0.37 * c.clip_durations[clip]
    world = c.world_transforms(c.sample_clip_local(clip, t))
    posed = c.skin_vertices(world)
    np.testing.assert_allclose(posed, c.pose_at_time(clip, t), atol=1e-5)
    # The free function (used on proxies and changed rigs) is the same LBS.
    free = n.skin_vertices(c.rest_vertices, c.weights, c.inverse_bind, world)
    np.testing.assert_allclose(free, posed, atol=1e-5)
    assert np.abs(posed - c.rest_vertices).max() > 1e-2  # the frame actually moves
    # Rest world transforms reproduce the rest mesh.
    rest_world = np.linalg.inv(c.inverse_bind)
    np.testing.assert_allclose(c.skin_vertices(rest_world.astype(np.float32)), c.rest_vertices,
                               atol=1e-4)


def test_errors_name_the_problem():
    n = require_native()
    with pytest.raises(FileNotFoundError, match="nope.glb"):
        n.load_character("/nonexistent/nope.glb")
    with pytest.raises(ValueError, match="3 columns"):
        n.vertex_normals(np.zeros((4, 2), np.float32), np.zeros((1, 3), np.int32))


@pytest.mark.parametrize("asset", ["kaykit-adventurers/Mage.glb", "quaternius-animals/Fox.glb",
                                   "zeroad-units/horse.glb", "ogre-ninja/ninja.glb"])
def test_normals_and_edges_match_torch_reference(asset):
    n = require_native()
    c = n.load_character(str(require_shared() / asset))
    v, f = c.rest_vertices, c.faces
    centre, scale = n.compute_normalization(v)
    vn = n.normalize(v, centre, scale)
    edges = n.graph_edges(len(vn), f)
    ref = reference_one_ring_edges(torch.from_numpy(f.astype(np.int64)), len(vn))
    assert edges.dtype == np.int64
    assert torch.equal(torch.from_numpy(edges), ref)
    normals = n.vertex_normals(vn, f)
    ref_n = reference_vertex_normals(torch.from_numpy(vn), torch.from_numpy(f.astype(np.int64)))
    # Zero normals (cancelling/degenerate) may differ by the thresholds; all others agree.
    both = (np.linalg.norm(normals, axis=1) > 0.5) & (ref_n.norm(dim=1).numpy() > 0.5)
    assert both.mean() > 0.99
    np.testing.assert_allclose(normals[both], ref_n.numpy()[both], atol=1e-4)
    feats = n.vertex_features(v, f, centre, scale)
    np.testing.assert_allclose(feats[:, :3], vn, atol=1e-6)


def test_proxy_maps_back_to_original_vertices():
    n = require_native()
    c = n.load_character(str(require_shared() / "kaykit-adventurers/Knight.glb"))
    proxy = n.build_proxy(c.rest_vertices, c.faces, max_faces=1000)
    assert not proxy.identity and len(proxy.faces) <= 1100
    idx = proxy.to_original
    np.testing.assert_array_equal(proxy.vertices, c.rest_vertices[idx])
    # Transferring the proxy's own weights back gives every kept vertex its weights exactly.
    back = proxy.transfer_to_original(c.weights[idx])
    np.testing.assert_allclose(back[idx], c.weights[idx], atol=1e-6)
    np.testing.assert_allclose(back.sum(axis=1), 1.0, atol=1e-5)
    import pickle

    again = pickle.loads(pickle.dumps(proxy))
    np.testing.assert_array_equal(again.transfer_to_original(c.weights[idx]), back)


def test_read_bvh_forward_kinematics():
    n = require_native()
    bvh = n.read_bvh(str(require_shared() / "mocap-bvh/01_01.bvh"))
    assert len(bvh["joint_names"]) == 31 and bvh["world"].shape[1:] == (31, 4, 4)
    assert bvh["world"].shape[0] == bvh["num_frames"] == 2752
    # A child's world position is its parent's world transform applied to its offset.
    j = 5
    p = bvh["parents"][j]
    w = bvh["world"][100]
    expected = w[p, :3, :3] @ bvh["offsets"][j] + w[p, :3, 3]
    np.testing.assert_allclose(w[j, :3, 3], expected, atol=1e-3)
