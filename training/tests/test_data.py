"""AssetDataset: pairing, proportions, determinism and the data report."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest
import torch

from rigless_train.data import AssetDataset
from rigless_train.data_types import PoseDataset, collate
from rigless_train.poses import anchor_locals, clip_locals, random_locals
from requirements import require_native, require_shared

# A small but representative subset: a clip-sharing humanoid group (KayKit), a quadruped group
# with re-parented IK feet (Quaternius horses), a single character and a fish group.
SUBSET = ["kaykit-adventurers/*", "quaternius-animals/Horse*.glb", "quaternius-animals/Donkey.glb",
          "ogre-ninja/*", "quaternius-creatures/Koi.glb", "quaternius-creatures/Shark.glb",
          "gltf-samples/SimpleSkin.gltf"]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> AssetDataset:
    require_native()
    require_shared()
    out = tmp_path_factory.mktemp("run")
    cache = os.environ.get("RIGLESS_TEST_CACHE", str(Path.home() / ".cache" / "rigless"))
    return AssetDataset(include=SUBSET, proxy_face_budget=1000, length=1000, cache_dir=cache,
                        out_dir=str(out), spread_samples=32, verbose=False)


def _entry(ds: AssetDataset, key: str):
    return next(e for e in ds.entries if e.prepared.key == key)


def test_report_lists_every_character_and_skip(dataset):
    assert isinstance(dataset, PoseDataset)
    files = {c["file"] for c in dataset.report["characters"]}
    assert "kaykit-adventurers/Knight.glb" in files and "ogre-ninja/ninja.glb" in files
    assert len(files) == 9
    skipped = {s["file"]: s["reason"] for s in dataset.report["skipped"]}
    assert "min_vertices" in skipped["gltf-samples/SimpleSkin.gltf"]
    saved = json.loads(dataset.report_path.read_text())
    assert saved["characters"] == dataset.report["characters"]
    horse = next(c for c in dataset.report["characters"] if c["file"].endswith("/Horse.glb"))
    assert horse["reparented"]["IKFrontLeg.L"] == "FrontLowerLeg.L"
    assert all(c["proxy_faces"] <= 1100 for c in dataset.report["characters"])
    assert abs(sum(dataset.pair_kinds.values()) - 1) < 1e-9


def test_paired_sample_same_local_rotations_different_characters(dataset):
    knight = _entry(dataset, "kaykit-adventurers/Knight.glb")
    mage = _entry(dataset, "kaykit-adventurers/Mage.glb")
    clip = next(c for c in knight.prepared.clips if c.name == "Walking_A")
    frame = clip.local[len(clip.times) // 2]
    loc_k = clip_locals(knight.prepared.rig, knight.prepared.rig, frame)
    loc_m = clip_locals(mage.prepared.rig, knight.prepared.rig, frame)
    order = [mage.prepared.rig.joint_names.index(n) for n in knight.prepared.rig.joint_names]
    non_root = knight.prepared.rig.parents >= 0
    np.testing.assert_allclose(loc_k[non_root, :3, :3], loc_m[order][non_root, :3, :3], atol=1e-6)
    # The dataset's clip pairs: two different characters of one group, both moved.
    rng_seen = 0
    for i in range(40):
        s = dataset.sample(i, 3)
        if s.source.name.split(" [")[0] == s.target.name.split(" [")[0]:
            continue  # a proportions sample
        src_key = s.source.name.split(" [")[0]
        tgt_key = s.target.name.split(" [")[0]
        assert src_key != tgt_key
        groups = {e.prepared.name: e.prepared.skeleton for e in dataset.entries}
        assert groups[src_key] == groups[tgt_key]
        assert s.source_posed.shape == s.source.rest.shape
        assert s.target_posed.shape == s.target.rest.shape
        rng_seen += 1
    assert rng_seen > 5


def test_random_pose_pairs_match_per_joint(dataset):
    knight = _entry(dataset, "kaykit-adventurers/Knight.glb")
    rig = knight.prepared.rig
    rv = dataset._random_rotvecs(np.random.default_rng(0), rig.joint_names)
    local = random_locals(rig, rv, knight.rotated)
    world = anchor_locals(rig, local)
    # The anchor keeps its rest position and rotation; other joints rotate.
    np.testing.assert_allclose(world[rig.anchor], rig.rest_world[rig.anchor], atol=1e-5)
    assert np.abs(local[knight.rotated] - rig.rest_local[knight.rotated]).max() > 0.05


def test_proportions_change_shape_not_pose(dataset):
    found = 0
    for i in range(200):
        rng = np.random.default_rng([dataset.seed, i, 11])
        kinds = list(dataset.pair_kinds)
        kind = kinds[int(rng.choice(len(kinds), p=[dataset.pair_kinds[k] for k in kinds]))]
        if kind != "proportions":
            continue
        s = dataset.sample(i, 11)
        assert s.source.name.split(" [")[0] == s.target.name.split(" [")[0]
        assert "[copy" in s.target.name
        # Same vertices and faces, different rest proportions...
        assert s.source.rest.shape == s.target.rest.shape
        assert torch.equal(s.source.faces, s.target.faces)
        assert (s.source.rest - s.target.rest).norm(dim=1).max() > 0.02
        # ...and the same pose: per edge, the rotation of the local frame of each part is
        # shared, so the posed-minus-rest displacement pattern correlates strongly.
        d_src = (s.source_posed - s.source.rest).flatten()
        d_tgt = (s.target_posed - s.target.rest).flatten()
        if d_src.norm() > 0.05:
            corr = torch.dot(d_src, d_tgt) / (d_src.norm() * d_tgt.norm())
            assert corr > 0.5
        found += 1
        if found == 4:
            break
    assert found == 4


def test_proportions_copy_in_rest_pose_is_exact_lbs(dataset):
    entry = _entry(dataset, "kaykit-adventurers/Rogue.glb")
    char, rig, centre, scale = dataset._variant(entry, {"legs": 1.4, "head": 1.8}, "copy")
    # Posing the copy with its own rest transforms reproduces its rest mesh (consistent rig).
    posed = dataset._posed(entry, rig, ("random", {n: np.zeros(3) for n in rig.joint_names}),
                           centre, scale)
    np.testing.assert_allclose(posed.numpy(), char.rest.numpy(), atol=1e-4)
    height = rig.full_rest[:, 1].max() - rig.full_rest[:, 1].min()
    original = entry.prepared.rig.full_rest
    assert height > 1.05 * (original[:, 1].max() - original[:, 1].min())


def test_deterministic_for_index_and_seed(dataset):
    a, b, c = dataset.sample(17, 5), dataset.sample(17, 5), dataset.sample(17, 6)
    assert a.source.name == b.source.name and a.target.name == b.target.name
    assert torch.equal(a.source_posed, b.source_posed)
    assert torch.equal(a.target_posed, b.target_posed)
    assert a.unpaired is not None and a.unpaired.name == b.unpaired.name
    assert not (a.source.name == c.source.name and torch.equal(a.source_posed, c.source_posed))


def test_samples_collate_and_are_normalised(dataset):
    samples = [dataset.sample(i, 0) for i in range(4)]
    batch = collate(samples, "cpu")
    assert batch.size == 4
    for s in samples:
        for ch in (s.source, s.target, s.unpaired):
            extent = ch.rest.max(dim=0).values - ch.rest.min(dim=0).values
            assert 0.9 < float(extent[1]) <= 1.0 + 1e-4  # full-mesh height 1, proxy inside
            assert ch.gt_skinning is not None and ch.gt_skinning.shape[0] == ch.num_vertices
            assert ch.edge_index.dtype == torch.int64
