"""BVH mocap on humanoid rigs: joint roles, world-rotation-delta retargeting, mocap pairs."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from rigless_train import mocap, native
from rigless_train.data import AssetDataset, shared_dir
from rigless_train.poses import anchor_locals, skin
from requirements import require_native, require_shared

CMU = "01_01.bvh"
SUBSET = ["kaykit-adventurers/Knight.glb", "kaykit-adventurers/Mage.glb",
          "kenney-mini-characters/character-male-a.glb", "zeroad-units/m_naked.glb",
          "assimp-rigged-misc/mrfixit.glb", "ogre-ninja/ninja.glb"]


def _require() -> Path:
    require_native()
    return require_shared("assets/mocap-bvh/" + CMU).parents[1]


@pytest.fixture(scope="module")
def dataset(tmp_path_factory) -> AssetDataset:
    _require()
    cache = os.environ.get("RIGLESS_TEST_CACHE", str(Path.home() / ".cache" / "rigless"))
    return AssetDataset(include=SUBSET, proxy_face_budget=1000, length=100, cache_dir=cache,
                        spread_samples=32, verbose=False, mocap_fps=10.0,
                        pair_kinds={"mocap_pair": 1.0})


@pytest.fixture(scope="module")
def cmu() -> mocap.Motion:
    return mocap.load_motion(_require() / "mocap-bvh" / CMU, fps=10.0)


def _entry(ds: AssetDataset, key: str):
    return next(e for e in ds.entries if e.prepared.key == key)


def test_roles_on_cmu_boxing_and_knight(cmu, dataset):
    names = {r: cmu.joint_names[j] for r, j in cmu.roles.items()}
    assert names["hips"] == "Hips" and names["chest"] == "Spine1" and names["head"] == "Head"
    assert names["shoulder_l"] == "LeftShoulder" and names["upper_arm_l"] == "LeftArm"
    assert names["forearm_r"] == "RightForeArm" and names["upper_leg_r"] == "RightUpLeg"
    assert names["lower_leg_l"] == "LeftLeg" and names["foot_l"] == "LeftFoot"
    assert not mocap.missing_roles(cmu.roles)
    # Boxing: "Shoulder" is the upper arm (under "Collar"), "Hip" the upper leg.
    boxing = mocap.load_motion(shared_dir() / "assets" / "mocap-bvh" / "Boxing_Toes.bvh", fps=10)
    b = {r: boxing.joint_names[j] for r, j in boxing.roles.items()}
    assert (b["shoulder_l"], b["upper_arm_l"], b["forearm_l"]) == ("LeftCollar", "LeftShoulder",
                                                                    "LeftElbow")
    assert (b["upper_leg_r"], b["lower_leg_r"], b["spine"]) == ("RightHip", "RightKnee", "Ab")
    knight = _entry(dataset, "kaykit-adventurers/Knight.glb").prepared.rig
    roles, reason = mocap.rig_roles(knight)
    assert roles is not None, reason
    k = {r: knight.joint_names[j] for r, j in roles.items()}
    assert k["hips"] == "hips" and k["chest"] == "chest" and k["head"] == "head"
    assert (k["upper_arm_l"], k["forearm_l"]) == ("upperarm.l", "lowerarm.l")
    assert (k["upper_leg_r"], k["lower_leg_r"]) == ("upperleg.r", "lowerleg.r")


def test_unusable_rigs_are_listed_with_reasons(dataset):
    skipped = {s["file"]: s["reason"] for s in dataset.report["mocap"]["skipped"]}
    assert "not humanoid" in skipped["ogre-ninja/ninja.glb"]
    assert "HandGoal" in skipped["assimp-rigged-misc/mrfixit.glb"]
    assert set(dataset.report["mocap"]["characters"]) == set(SUBSET) - set(skipped)


def test_zero_rotation_frame_gives_rest_pose(cmu, dataset):
    for key in ("kaykit-adventurers/Knight.glb", "zeroad-units/m_naked.glb"):
        rig = _entry(dataset, key).prepared.rig
        roles, _ = mocap.rig_roles(rig)
        local = mocap.retarget_locals(rig, roles, cmu, cmu.rest_world, align_rest=False)
        np.testing.assert_allclose(local, rig.rest_local, atol=1e-5)
        posed = skin(rig, anchor_locals(rig, local))
        np.testing.assert_allclose(posed, rig.rest, atol=1e-4 * np.ptp(rig.rest[:, 1]))


def test_aligned_bones_follow_bvh_bones(cmu, dataset):
    # 0 A.D.'s rest is an A-pose: aligned, its limbs point along the BVH's limbs at any frame
    # (at rest: the T-pose), unaligned the arms are off by the rest difference.
    rig = _entry(dataset, "zeroad-units/m_naked.glb").prepared.rig
    roles, _ = mocap.rig_roles(rig)
    n = native.load()
    for world in (cmu.rest_world, cmu.world[cmu.num_frames // 2]):
        aligned = n.world_transforms(rig.parents, mocap.retarget_locals(rig, roles, cmu, world))
        errors = mocap.bone_angle_errors(rig, roles, cmu, world, aligned)
        limbs = [e for r, e in errors.items() if r.startswith(("upper_", "forearm", "lower_"))]
        assert len(limbs) == 8 and max(limbs) < 0.5
    raw = n.world_transforms(rig.parents, mocap.retarget_locals(rig, roles, cmu, cmu.rest_world,
                                                                align_rest=False))
    assert mocap.bone_angle_errors(rig, roles, cmu, cmu.rest_world, raw)["upper_arm_l"] > 30


def test_mocap_pair_deterministic_and_posed(dataset):
    assert dataset.pair_kinds == {"mocap_pair": 1.0}
    a, b = dataset.sample(5, 1), dataset.sample(5, 1)
    assert a.source.name == b.source.name and a.target.name == b.target.name
    assert np.array_equal(a.source_posed.numpy(), b.source_posed.numpy())
    assert np.array_equal(a.target_posed.numpy(), b.target_posed.numpy())
    c = dataset.sample(6, 1)
    assert not np.array_equal(a.source_posed.numpy(), c.source_posed.numpy())
    for s in (a, c):
        assert s.source.name.split(" [")[0] != s.target.name.split(" [")[0]
        assert s.source_posed.shape == s.source.rest.shape
        assert s.target_posed.shape == s.target.rest.shape
        moved = (s.source_posed - s.source.rest).norm(dim=1).max()
        assert moved > 0.01  # normalised units (height 1): the mocap pose moved something
