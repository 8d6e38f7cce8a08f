"""Samples for training the skinning predictor on canonical slots (docs/parts.md).

A sample is one character's mesh as the network sees a rest mesh (the proxy, normalised by its
own bounding box) and its per-vertex slot targets (rigless_train.slots.slot_targets: the skin
weights summed per slot). Every sample is a pure function of (index, seed).

Generalisation with ~80 characters comes from varying everything that should not change the
answer (docs/parts.md §Training):
- the pose of the "rest" input: the bind pose, a clip frame of the character's group, or a
  random pose (a user's rest mesh may be a T-pose, an A-pose or relaxed);
- proportions: bone-length changes of the proportions ranges (rigless_train.poses);
- left/right mirroring, with the slot targets swapped (MIRROR);
- a small rotation about the up axis, and vertex noise;
- the proxy budget (how finely the network sees the surface).
"""

from __future__ import annotations

import hashlib
import math
import pickle
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

import numpy as np
import torch

from rigless_train import native, slots
from rigless_train.data import AssetDataset, _Entry
from rigless_train.data_types import Character
from rigless_train.poses import PROPORTION_RANGES, anchor_locals, clip_locals, random_locals, skin

# Bump when the cached per-character slot data changes meaning.
FORMAT = 1


@dataclass
class ProxyLevel:
    """One proxy budget of a character: proxy vertex -> original vertex, faces, graph."""

    budget: int
    to_original: np.ndarray  # P int32
    faces: np.ndarray  # F×3 int32 (proxy vertex indices)
    edge_index: np.ndarray  # 2×E int64


@dataclass
class SlotCharacter:
    entry: _Entry
    joint_slot: np.ndarray  # J slot ids (rig joint order)
    targets: np.ndarray  # N_full×K slot targets
    levels: list[ProxyLevel]


@dataclass
class PartsSample:
    character: Character  # rest = the input mesh, normalised by its own bounding box
    targets: torch.Tensor  # N×K slot targets (rows sum to 1)
    key: str


class PartsDataset:
    """Slot-supervised samples over the characters of an AssetDataset (same loading options,
    same exclusions: a held-out character never reaches training)."""

    def __init__(
        self,
        budgets: tuple[int, ...] = (1000, 1500, 2500),
        pose_probability: float = 0.6,
        random_pose_share: float = 0.4,
        pose_sigma: float = 0.3,
        proportions_probability: float = 0.5,
        mirror_probability: float = 0.5,
        max_yaw_degrees: float = 15.0,
        noise: float = 0.002,
        length: int = 1_000_000,
        seed: int = 0,
        cache_dir: Optional[str] = None,
        **asset_options: Any,
    ) -> None:
        asset_options.setdefault("spread_samples", 0)
        asset_options.setdefault("unpaired", False)
        self.assets = AssetDataset(cache_dir=cache_dir, **asset_options)
        self.budgets = tuple(budgets)
        self.pose_probability, self.random_pose_share = pose_probability, random_pose_share
        self.pose_sigma = pose_sigma
        self.proportions_probability = proportions_probability
        self.mirror_probability, self.max_yaw = mirror_probability, math.radians(max_yaw_degrees)
        self.noise, self.length, self.seed = noise, length, seed
        cache = Path(cache_dir) if cache_dir else Path.home() / ".cache" / "rigless"
        self.characters = [self._prepare(e, cache) for e in self.assets.entries]
        # Groups are drawn uniformly, then a member: 19 0 A.D. humans must not outvote a
        # single fish or elephant.
        self.groups = [members for _, members in sorted(self.assets.groups.items())]

    def _prepare(self, entry: _Entry, cache: Path) -> SlotCharacter:
        from rigless_train.slot_sheet import character_slot_table

        p = entry.prepared
        table, _ = character_slot_table(p)
        targets = slots.slot_targets(p.rig.full_weights, table)
        digest = hashlib.sha256(repr((p.content_hash, self.budgets)).encode()).hexdigest()[:16]
        stem = re.sub(r"[^A-Za-z0-9_.-]", "_", p.key)
        path = cache / f"parts-v{FORMAT}" / f"{stem}-{digest}.pkl"
        if path.exists():
            with open(path, "rb") as f:
                levels = pickle.load(f)
        else:
            n = native.load()
            levels = []
            for budget in self.budgets:
                proxy = n.build_proxy(p.rig.full_rest, p.faces, max_faces=budget)
                faces = np.asarray(proxy.faces, np.int32)
                to_original = np.asarray(proxy.to_original, np.int32)
                levels.append(ProxyLevel(budget, to_original, faces,
                                         n.graph_edges(len(to_original), faces)))
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_suffix(".tmp")
            with open(tmp, "wb") as f:
                pickle.dump(levels, f, protocol=pickle.HIGHEST_PROTOCOL)
            tmp.replace(path)
        return SlotCharacter(entry, table, targets, levels)

    def __len__(self) -> int:
        return self.length

    def summary(self) -> dict[str, object]:
        return {
            "source": "rigless_train.parts_data:PartsDataset",
            "characters": [c.entry.prepared.key for c in self.characters],
            "skipped": self.assets.skipped,
            "budgets": list(self.budgets),
            "pose_probability": self.pose_probability,
            "proportions_probability": self.proportions_probability,
            "mirror_probability": self.mirror_probability,
            "max_yaw_degrees": math.degrees(self.max_yaw),
            "noise": self.noise,
            "seed": self.seed,
        }

    def _full_vertices(self, rng: np.random.Generator, i: int) -> np.ndarray:
        """The full mesh of character i in a drawn pose and proportions (asset units)."""
        a = self.assets
        entry = a.entries[i]
        rig = entry.prepared.rig
        if rng.random() < self.proportions_probability:
            kind = "humanoid" if entry.prepared.kind == "humanoid" else "animal"
            factors = a._factors(rng, entry, PROPORTION_RANGES[kind], 0.0)
            _, rig, _, _ = a._variant(entry, factors, "parts")
        if rng.random() >= self.pose_probability:
            return rig.full_rest
        group = a.groups[entry.prepared.skeleton]
        donors = [d for d in group if a.entries[d].prepared.clips]
        if donors and rng.random() >= self.random_pose_share:
            d = donors[int(rng.integers(len(donors)))]
            clips = a.entries[d].prepared.clips
            c = int(rng.integers(len(clips)))
            f = int(rng.integers(len(clips[c].times)))
            local = clip_locals(rig, a.entries[d].prepared.rig, clips[c].local[f])
        else:
            rotvecs = dict(zip(sorted(rig.joint_names),
                               rng.normal(0.0, self.pose_sigma, size=(len(rig.joint_names), 3))))
            local = random_locals(rig, rotvecs, entry.rotated)
        return skin(rig, anchor_locals(rig, local), full=True)

    def sample(self, index: int, seed: int) -> PartsSample:
        rng = np.random.default_rng([self.seed, index, seed])
        members = self.groups[int(rng.integers(len(self.groups)))]
        i = members[int(rng.integers(len(members)))]
        sc = self.characters[i]
        level = sc.levels[int(rng.integers(len(sc.levels)))]
        full = self._full_vertices(rng, i).astype(np.float64)
        vertices = full[level.to_original]
        targets = sc.targets[level.to_original]
        faces = level.faces
        if rng.random() < self.mirror_probability:
            vertices[:, 0] *= -1.0
            faces = faces[:, [0, 2, 1]]  # keep the winding outward after the reflection
            targets = targets[:, slots.MIRROR]
        yaw = rng.uniform(-self.max_yaw, self.max_yaw)
        c, s = math.cos(yaw), math.sin(yaw)
        vertices = vertices @ np.array([[c, 0.0, -s], [0.0, 1.0, 0.0], [s, 0.0, c]])
        n = native.load()
        v32 = np.ascontiguousarray(vertices, np.float32)
        centre, scale = n.compute_normalization(v32)
        normalised = n.normalize(v32, centre, scale)
        if self.noise > 0:
            normalised = normalised + rng.normal(0.0, self.noise, normalised.shape).astype(np.float32)
        char = Character(
            name=sc.entry.prepared.name, rest=torch.from_numpy(np.ascontiguousarray(normalised)),
            faces=torch.from_numpy(faces.astype(np.int64)),
            edge_index=torch.from_numpy(level.edge_index))
        return PartsSample(char, torch.from_numpy(np.ascontiguousarray(targets, np.float32)),
                           sc.entry.prepared.key)
