"""SyntheticDataset: procedurally built tube stick-figures with known parts and poses.

Every character shares one 11-bone humanoid skeleton (hips, chest, head, two 2-bone arms, two
2-bone legs) with its own bone lengths, thickness and tube resolution (so vertex counts
differ). Each bone is an open tube skinned to it, blending into the parent bone near its head
(ground-truth skinning with max weight > 0.9 on most vertices). A pose is a random local
rotation per bone (rotation vector ~ N(0, σ²) per axis, σ/3 for the root) posed by forward
kinematics and LBS, so a source/target pair in the same pose has exact ground truth. For
tests and smoke training only: real data comes from the C++ loaders.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from rigless_train.articulation import farthest_point_sampling
from rigless_train.data_types import Character, TrainingSample
from rigless_train.graph import normalise_rest, reference_one_ring_edges

# (name, parent bone) of the shared skeleton; order = GT skinning columns.
BONES: tuple[tuple[str, int], ...] = (
    ("hips", -1), ("chest", 0), ("head", 1),
    ("upperarm_l", 1), ("lowerarm_l", 3), ("upperarm_r", 1), ("lowerarm_r", 5),
    ("upperleg_l", 0), ("lowerleg_l", 7), ("upperleg_r", 0), ("lowerleg_r", 9),
)  # fmt: skip
# Fraction of a bone's length over which it blends into its parent.
_BLEND = 0.2


@dataclass
class _Rig:
    heads: np.ndarray  # J×3 bone head (joint) positions, rest
    vertices: np.ndarray  # N×3 rest, asset units
    faces: np.ndarray  # M×3
    skinning: np.ndarray  # N×J


def _rotation(rotvec: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(rotvec))
    if angle < 1e-12:
        return np.eye(3)
    k = rotvec / angle
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * (kx @ kx)


def _tube(head: np.ndarray, tail: np.ndarray, radius: float, ring: int, segments: int):
    """Open tube from head to tail: (vertices, faces, s = position along the bone in [0,1])."""
    axis = tail - head
    d = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0, 0]) if abs(d[0]) < 0.9 else np.array([0, 0, 1.0])
    e1 = np.cross(d, helper)
    e1 /= np.linalg.norm(e1)
    e2 = np.cross(d, e1)
    s = np.repeat(np.linspace(0, 1, segments + 1), ring)
    theta = np.tile(np.arange(ring) * 2 * math.pi / ring, segments + 1)
    verts = head + s[:, None] * axis + radius * (
        np.cos(theta)[:, None] * e1 + np.sin(theta)[:, None] * e2
    )
    faces = []
    for a in range(segments):
        for b in range(ring):
            v00, v01 = a * ring + b, a * ring + (b + 1) % ring
            v10, v11 = v00 + ring, v01 + ring
            # (e1, e2, d) is right-handed, so this winding makes normals point outwards.
            faces += [(v00, v01, v11), (v00, v11, v10)]
    return verts, np.asarray(faces, dtype=np.int64), s


def _build_rig(rng: np.random.Generator, resolution: float) -> _Rig:
    f = lambda lo, hi: float(rng.uniform(lo, hi))  # noqa: E731
    hip_y, torso, head = f(0.8, 1.2), f(0.5, 0.8), f(0.2, 0.45)
    sw, hw = f(0.15, 0.25), f(0.08, 0.14)
    ua, la, ul, ll = f(0.25, 0.4), f(0.2, 0.35), f(0.35, 0.55), f(0.35, 0.55)
    hip_y = max(hip_y, ul + ll + 0.05)
    chest_y = hip_y + torso
    shoulder = chest_y - 0.05
    heads = np.array(
        [[0, hip_y, 0], [0, hip_y + 0.5 * torso, 0], [0, chest_y, 0],
         [sw, shoulder, 0], [sw + ua, shoulder, 0], [-sw, shoulder, 0], [-sw - ua, shoulder, 0],
         [hw, hip_y, 0], [hw, hip_y - ul, 0], [-hw, hip_y, 0], [-hw, hip_y - ul, 0]], float)  # fmt: skip
    tails = np.array(
        [heads[1], heads[2], [0, chest_y + head, 0],
         heads[4], [sw + ua + la, shoulder, 0], heads[6], [-sw - ua - la, shoulder, 0],
         heads[8], [hw, hip_y - ul - ll, 0], heads[10], [-hw, hip_y - ul - ll, 0]], float)  # fmt: skip
    thick = f(0.6, 1.5)
    radii = thick * np.array([0.12, 0.13, 0.1, 0.05, 0.04, 0.05, 0.04, 0.07, 0.055, 0.07, 0.055])
    ring = int(rng.choice([8, 10, 12]))
    verts, faces, skin = [], [], []
    count = 0
    for b, (_, parent) in enumerate(BONES):
        length = float(np.linalg.norm(tails[b] - heads[b]))
        segments = max(2, int(round(resolution * 14 * length / 0.5 * 8 / ring)))
        v, fc, s = _tube(heads[b], tails[b], float(radii[b]), ring, segments)
        w = np.zeros((len(v), len(BONES)))
        w[:, b] = 1.0
        if parent >= 0:
            to_parent = np.clip(0.5 * (1 - s / _BLEND), 0, None)
            w[:, parent] = to_parent
            w[:, b] = 1 - to_parent
        verts.append(v)
        faces.append(fc + count)
        skin.append(w)
        count += len(v)
    return _Rig(heads, np.concatenate(verts), np.concatenate(faces), np.concatenate(skin))


def pose_rig(rig: _Rig, local_rotvecs: np.ndarray) -> np.ndarray:
    """LBS of the rig with per-bone local rotations (J×3 rotation vectors) about bone heads."""
    world_r = [np.eye(3)] * len(BONES)
    world_head = [np.zeros(3)] * len(BONES)
    for b, (_, parent) in enumerate(BONES):
        if parent < 0:
            world_r[b] = _rotation(local_rotvecs[b])
            world_head[b] = rig.heads[b]
        else:
            offset = rig.heads[b] - rig.heads[parent]
            world_head[b] = world_head[parent] + world_r[parent] @ offset
            world_r[b] = world_r[parent] @ _rotation(local_rotvecs[b])
    out = np.zeros_like(rig.vertices)
    for b in range(len(BONES)):
        moved = (rig.vertices - rig.heads[b]) @ world_r[b].T + world_head[b]
        out += rig.skinning[:, b : b + 1] * moved
    return out


class SyntheticDataset:
    """Implements data_types.PoseDataset with procedurally generated characters."""

    def __init__(
        self,
        num_characters: int = 8,
        length: int = 10_000,
        resolution: float = 1.0,
        pose_sigma: float = 0.35,
        spread_samples: int = 256,
        seed: int = 0,
        unpaired: bool = True,
    ) -> None:
        if num_characters < 3:
            raise ValueError(f"SyntheticDataset needs >= 3 characters, got {num_characters}")
        self.num_characters = num_characters
        self.length = length
        self.resolution = resolution
        self.pose_sigma = pose_sigma
        self.spread_samples = spread_samples
        self.seed = seed
        self.unpaired = unpaired
        self._rigs: dict[int, tuple[_Rig, Character, np.ndarray, float]] = {}

    def __len__(self) -> int:
        return self.length

    def summary(self) -> dict[str, object]:
        return {
            "source": "synthetic tube stick figures (rigless_train.synthetic)",
            "num_characters": self.num_characters,
            "resolution": self.resolution,
            "pose_sigma": self.pose_sigma,
            "seed": self.seed,
        }

    def character(self, index: int) -> tuple[_Rig, Character, np.ndarray, float]:
        """(rig, normalised Character, normalisation centre, scale), cached per index."""
        if index not in self._rigs:
            rng = np.random.default_rng([self.seed, index])
            rig = _build_rig(rng, self.resolution)
            rest = torch.tensor(rig.vertices, dtype=torch.float32)
            normalised, centre, scale = normalise_rest(rest)
            faces = torch.from_numpy(rig.faces)
            spread = None
            if self.spread_samples > 0:
                spread = normalised[farthest_point_sampling(normalised, self.spread_samples)]
            char = Character(
                name=f"synthetic/{index}",
                rest=normalised,
                faces=faces,
                edge_index=reference_one_ring_edges(faces, rest.shape[0]),
                gt_skinning=torch.tensor(rig.skinning, dtype=torch.float32),
                spread_points=spread,
            )
            self._rigs[index] = (rig, char, centre.numpy(), float(scale))
        return self._rigs[index]

    def posed(self, index: int, rotvecs: np.ndarray) -> torch.Tensor:
        rig, _, centre, scale = self.character(index)
        return torch.tensor((pose_rig(rig, rotvecs) - centre) / scale, dtype=torch.float32)

    def random_pose(self, rng: np.random.Generator) -> np.ndarray:
        rotvecs = rng.normal(0.0, self.pose_sigma, size=(len(BONES), 3))
        rotvecs[0] /= 3
        return rotvecs

    def sample(self, index: int, seed: int) -> TrainingSample:
        rng = np.random.default_rng([self.seed, index, seed])
        chars = rng.choice(self.num_characters, size=3, replace=False)
        pose = self.random_pose(rng)
        return TrainingSample(
            source=self.character(int(chars[0]))[1],
            source_posed=self.posed(int(chars[0]), pose),
            target=self.character(int(chars[1]))[1],
            target_posed=self.posed(int(chars[1]), pose),
            unpaired=self.character(int(chars[2]))[1] if self.unpaired else None,
        )
