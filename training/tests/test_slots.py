"""The canonical slot template and the role tables (docs/parts.md)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest
import torch

from rigless_train import slots
from rigless_train.parts_data import PartsDataset
from requirements import require_native, require_shared


def test_template_is_a_tree_of_forty_named_slots():
    assert slots.K == 40 and len({s.name for s in slots.SLOTS}) == 40
    for k, parent in enumerate(slots.SLOT_PARENT):
        seen = {k}
        while parent >= 0:  # every chain of parents ends at the pelvis without a cycle
            assert parent not in seen
            seen.add(int(parent))
            parent = slots.SLOT_PARENT[parent]
    assert slots.SLOT_PARENT[slots.SLOT_INDEX["pelvis"]] == -1


def test_mirror_swaps_sides_and_is_an_involution():
    m = slots.MIRROR
    assert (m[m] == np.arange(slots.K)).all()
    assert m[slots.SLOT_INDEX["hand_l"]] == slots.SLOT_INDEX["hand_r"]
    assert m[slots.SLOT_INDEX["ear_r"]] == slots.SLOT_INDEX["ear_l"]
    assert m[slots.SLOT_INDEX["head"]] == slots.SLOT_INDEX["head"]


@pytest.mark.parametrize("name, kind", [
    ("B_Hip_Left", "hind"), ("FrontUpperLeg.L", "front"), ("BackShoulder.R", "hind"),
    ("IKFrontLeg.L", "helper"), ("Spine_Front03", "spine"), ("upperleg.l", "hind"),
    ("shoulder_L", "front"), ("Elephantidae_Trunk_3", "snout"), ("B_PTail1", "tail"), ("PonyTail", "hair"),
    ("MidBackLeg2.R", "midback"), ("r_hoof_back", "extremity"), ("handslot.r", "helper"),
    ("Bovidae_ReartLegTop_L", "hind"), ("Ear1.L", "ear"), ("Fox_jaw1", "jaw"),
])
def test_name_rules(name, kind):
    assert slots.joint_kind(name) == kind


def _skeleton(mirror_names: bool) -> slots.SkeletonInput:
    """A stick humanoid: hips, spine, chest, neck, head, two arms, two legs; each joint weights
    the vertices around it. With mirror_names the '.L' bones sit on -X (names that lie)."""
    names = ["hips", "spine", "chest", "neck", "head", "upperarm.L", "forearm.L", "hand.L",
             "upperarm.R", "forearm.R", "hand.R", "thigh.L", "shin.L", "foot.L",
             "thigh.R", "shin.R", "foot.R"]
    parents = [-1, 0, 1, 2, 3, 2, 5, 6, 2, 8, 9, 0, 11, 12, 0, 14, 15]
    side = -1.0 if mirror_names else 1.0
    pos = np.array([[0, 1.0, 0], [0, 1.2, 0], [0, 1.4, 0], [0, 1.55, 0], [0, 1.7, 0],
                    [0.2 * side, 1.45, 0], [0.45 * side, 1.45, 0], [0.65 * side, 1.45, 0],
                    [-0.2 * side, 1.45, 0], [-0.45 * side, 1.45, 0], [-0.65 * side, 1.45, 0],
                    [0.1 * side, 0.9, 0], [0.1 * side, 0.5, 0], [0.1 * side, 0.05, 0],
                    [-0.1 * side, 0.9, 0], [-0.1 * side, 0.5, 0], [-0.1 * side, 0.05, 0]])
    vertices = np.repeat(pos, 3, axis=0) + np.tile([[0.01, 0, 0], [0, 0.01, 0], [0, 0, 0.01]],
                                                    (len(pos), 1))
    weights = np.kron(np.eye(len(pos)), np.ones((3, 1))).astype(np.float32)
    return slots.SkeletonInput(names, np.array(parents), pos, weights, vertices)


@pytest.mark.parametrize("mirror_names", [False, True])
def test_humanoid_skeleton_maps_by_geometry(mirror_names):
    table, _ = slots.joint_slots(_skeleton(mirror_names))
    got = {n: slots.SLOTS[s].name for n, s in zip(_skeleton(False).names, table)}
    left, right = ("r", "l") if mirror_names else ("l", "r")
    assert got["hips"] == "pelvis" and got["chest"] == "chest" and got["head"] == "head"
    assert got["spine"] == "spine_lower" and got["neck"] == "neck_lower"
    # Sides follow the vertices (+X is the character's left), not the names.
    assert got["upperarm.L"] == f"upperarm_{left}" and got["hand.R"] == f"hand_{right}"
    assert got["thigh.L"] == f"thigh_{left}" and got["foot.R"] == f"foot_{right}"


def test_slot_targets_sum_weights_per_slot():
    weights = np.array([[0.5, 0.5, 0.0], [0.0, 0.2, 0.8]], np.float32)
    table = np.array([3, 3, 7])
    t = slots.slot_targets(weights, table)
    assert t.shape == (2, slots.K)
    np.testing.assert_allclose(t[:, 3], [1.0, 0.2])
    np.testing.assert_allclose(t[:, 7], [0.0, 0.8])
    np.testing.assert_allclose(t.sum(1), 1.0)


SUBSET = ["kaykit-adventurers/Knight.glb", "quaternius-animals/Horse.glb",
          "quaternius-creatures/Koi.glb", "zeroad-units/bull_a.glb"]


@pytest.fixture(scope="module")
def parts_dataset() -> PartsDataset:
    require_native()
    require_shared()
    cache = os.environ.get("RIGLESS_TEST_CACHE", str(Path.home() / ".cache" / "rigless"))
    return PartsDataset(include=SUBSET, budgets=(800, 1500), cache_dir=cache, verbose=False)


def test_real_characters_use_the_slots_their_bodies_have(parts_dataset):
    used = {c.entry.prepared.key: {slots.SLOTS[k].name for k in set(c.targets.argmax(1))}
            for c in parts_dataset.characters}
    knight = used["kaykit-adventurers/Knight.glb"]
    assert {"head", "hand_l", "hand_r", "foot_l", "foot_r", "chest"} <= knight
    assert not any(s.startswith("tail") for s in knight)
    horse = used["quaternius-animals/Horse.glb"]
    assert {"head", "tail_1", "thigh_l", "upperarm_r", "neck_lower"} <= horse
    koi = used["quaternius-creatures/Koi.glb"]
    assert {"head", "tail_2"} <= koi and not any(s.endswith(("_l", "_r")) for s in koi)
    # 0 A.D. bovidae name their right legs _L: geometry decides, so the left legs are on +X.
    bull = next(c for c in parts_dataset.characters if c.entry.prepared.key.endswith("bull_a.glb"))
    rest = bull.entry.prepared.rig.full_rest
    labels = bull.targets.argmax(1)
    assert rest[labels == slots.SLOT_INDEX["thigh_l"], 0].mean() > 0
    assert rest[labels == slots.SLOT_INDEX["thigh_r"], 0].mean() < 0


def test_samples_are_deterministic_and_mirroring_swaps_targets(parts_dataset):
    a, b = parts_dataset.sample(3, 11), parts_dataset.sample(3, 11)
    assert torch.equal(a.character.rest, b.character.rest) and torch.equal(a.targets, b.targets)
    np.testing.assert_allclose(a.targets.sum(1).numpy(), 1.0, atol=1e-5)
    # Normalised as the service normalises a rest mesh: height 1, box centre at the origin.
    v = a.character.rest.numpy()
    assert abs((v[:, 1].max() - v[:, 1].min()) - 1.0) < 0.05
    # Over many samples (posed, rotated, mirrored), the left hand lies on +X: mirrored
    # samples swap the targets with the geometry.
    xs = []
    for i in range(40):
        s = parts_dataset.sample(i, 5)
        left = s.targets.argmax(1) == slots.SLOT_INDEX["hand_l"]
        if left.any():
            xs.append(float(s.character.rest[left, 0].mean()))
    assert len(xs) >= 10 and np.mean(np.array(xs) > 0) >= 0.9
