"""AssetDataset: training samples from the rigged characters of ../shared/assets.

Every sample is a pure function of (index, seed) (data_types.PoseDataset). Pair kinds, each
drawn with its configured probability (docs/training-data.md):
  clip_pair     two characters of one skeleton group on the same clip frame (a clip of one of
                them, played on both by joint name);
  random_pair   two characters of one group in the same random pose (rotation vectors
                ~ N(0, σ²) per axis in local frames below the anchor joint);
  proportions   a character (or a copy) and a copy with changed bone lengths, same pose;
  mocap_pair    two humanoid characters posed by the same BVH frame (rigless_train.mocap: joint
                roles, world-rotation deltas; off by default);
and every target (and the unpaired character) may additionally get the part-scaling
augmentation of docs/network.md. The unpaired character is any character. Meshes are the proxies
(C++ BuildProxy at proxy_face_budget) normalised by their full rest mesh (C++); posed frames use
their rest's normalisation and keep the anchor joint at rest (root motion removed).
"""

from __future__ import annotations

import fnmatch
import json
import os
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional

import numpy as np
import torch

from rigless_train import mocap, native
from rigless_train.articulation import farthest_point_sampling
from rigless_train.assets import PreparedCharacter, character_files, load_prepared
from rigless_train.data_types import Character, TrainingSample
from rigless_train.poses import (AUGMENT_RANGES, PROPORTION_RANGES, Rig, anchor_locals,
                                 bone_directions, clip_locals, log_uniform, random_locals,
                                 scaled_rig, skin)

REPO = Path(__file__).resolve().parents[2]
# mocap_pair is off by default (docs/training-data.md: BVH motion); > 0 loads the BVH files.
DEFAULT_PAIR_KINDS = {"clip_pair": 0.45, "random_pair": 0.2, "proportions": 0.35,
                      "mocap_pair": 0.0}
# Files skipped by default, with the reason (reported).
DEFAULT_EXCLUDE = {
    "quaternius-creatures/Wasp.glb": "faces +X (assets README); the network expects +Z",
}


def shared_dir() -> Path:
    return Path(os.environ.get("RIGLESS_SHARED", REPO.parent / "shared"))


@dataclass
class _Entry:
    prepared: PreparedCharacter
    character: Character  # the unmodified proxy as the network sees it
    fps_index: Optional[np.ndarray]
    directions: np.ndarray  # J×3 bone directions for bone-length changes
    rotated: np.ndarray  # J bool: joints a random pose rotates


class AssetDataset:
    """Implements data_types.PoseDataset over the characters of <shared>/assets."""

    def __init__(
        self,
        shared: Optional[str] = None,
        length: int = 100_000,
        seed: int = 0,
        proxy_face_budget: int = 1500,
        pair_kinds: Optional[dict[str, float]] = None,
        augment_probability: float = 0.5,
        pose_sigma: float = 0.3,
        clip_fps: float = 15.0,
        max_clip_frames: int = 40,
        spread_samples: int = 256,
        min_vertices: int = 50,
        exclude: Optional[dict[str, str]] = None,
        include: Optional[list[str]] = None,
        cache_dir: Optional[str] = None,
        out_dir: Optional[str] = None,
        unpaired: bool = True,
        verbose: bool = True,
        mocap_dir: Optional[str] = None,
        mocap_fps: float = 30.0,
        mocap_align_rest: bool = True,
        holdout: bool = False,
    ) -> None:
        t0 = time.perf_counter()
        native.load()
        self.shared = Path(shared) if shared else shared_dir()
        self.assets_dir = self.shared / "assets"
        if not self.assets_dir.is_dir():
            raise FileNotFoundError(f"assets folder {self.assets_dir} not found (set RIGLESS_SHARED "
                                    "or data.shared to the folder holding assets/)")
        self.length, self.seed = length, seed
        self.proxy_face_budget = proxy_face_budget
        kinds = dict(pair_kinds or DEFAULT_PAIR_KINDS)
        unknown = sorted(set(kinds) - set(DEFAULT_PAIR_KINDS))
        if unknown:
            raise ValueError(f"unknown pair kind(s) {unknown}; known: {sorted(DEFAULT_PAIR_KINDS)}")
        self.augment_probability, self.pose_sigma = augment_probability, pose_sigma
        self.spread_samples, self.unpaired = spread_samples, unpaired
        exclude = dict(DEFAULT_EXCLUDE if exclude is None else exclude)
        if holdout:  # leave out the held-out characters (rigless_train.holdout)
            from rigless_train.holdout import exclusions

            exclude.update(exclusions())
        cache = Path(cache_dir) if cache_dir else Path.home() / ".cache" / "rigless"
        self.skipped: list[dict[str, str]] = []
        self.entries: list[_Entry] = []
        cached = 0
        for path in character_files(self.assets_dir):
            key = path.relative_to(self.assets_dir).as_posix()
            if include is not None and not any(fnmatch.fnmatch(key, pat) for pat in include):
                continue  # not asked for: not a skip to report
            reason = exclude.get(key) or next(
                (r for pat, r in exclude.items() if fnmatch.fnmatch(key, pat)), None)
            if reason is not None:  # an exact key, or a glob pattern ("zeroad-units/bull_*.glb")
                self.skipped.append({"file": key, "reason": reason})
                continue
            try:
                prepared, hit = load_prepared(path, key, cache, proxy_face_budget, clip_fps,
                                              max_clip_frames)
            except (ValueError, RuntimeError, FileNotFoundError) as e:
                self.skipped.append({"file": key, "reason": f"cannot load: {e}"})
                continue
            cached += hit
            if len(prepared.rig.full_rest) < min_vertices:
                self.skipped.append({"file": key, "reason": f"{len(prepared.rig.full_rest)} "
                                     f"vertices < min_vertices {min_vertices}"})
                continue
            self.entries.append(self._entry(prepared))
        if len(self.entries) < 2:
            raise ValueError(f"AssetDataset: {len(self.entries)} usable characters in "
                             f"{self.assets_dir}; need >= 2 (skipped: {self.skipped})")
        groups: dict[str, list[int]] = {}
        for i, e in enumerate(self.entries):
            groups.setdefault(e.prepared.skeleton, []).append(i)
        self.groups = groups
        self.paired_groups = [g for g, m in groups.items() if len(m) >= 2]
        self.clip_groups = [g for g in self.paired_groups
                            if any(self.entries[i].prepared.clips for i in groups[g])]
        self.scalable = [i for i, e in enumerate(self.entries)
                         if any(g is not None for g in e.prepared.joint_groups)]
        self.mocap_align_rest = mocap_align_rest
        self.motions: list[mocap.Motion] = []
        self.mocap_rigs: list[tuple[int, dict[str, int]]] = []  # (entry, roles)
        self.mocap_alignment: dict[tuple[int, int], dict[str, np.ndarray]] = {}
        self.mocap_skipped: list[dict[str, str]] = []
        if kinds.get("mocap_pair", 0) > 0:
            self._load_mocap(Path(mocap_dir) if mocap_dir else self.assets_dir / "mocap-bvh",
                             mocap_fps)
        available = {"clip_pair": bool(self.clip_groups), "random_pair": bool(self.paired_groups),
                     "proportions": bool(self.scalable),
                     "mocap_pair": bool(self.motions) and len(self.mocap_rigs) >= 2}  # fmt: skip
        self.dropped_kinds = sorted(k for k in kinds if not available[k] and kinds[k] > 0)
        kinds = {k: p for k, p in kinds.items() if available[k] and p > 0}
        total = sum(kinds.values())
        if total <= 0:
            raise ValueError("AssetDataset: no pair kind has data and a positive probability")
        self.pair_kinds = {k: p / total for k, p in kinds.items()}
        self.load_seconds = time.perf_counter() - t0
        self.cache_hits = cached
        self.report = self._report()
        self.report_path = Path(out_dir) / "data_report.json" if out_dir else None
        if self.report_path is not None:
            self.report_path.parent.mkdir(parents=True, exist_ok=True)
            with open(self.report_path, "w", encoding="utf-8") as f:
                json.dump(self.report, f, indent=1)
        if verbose:
            print(self.report_text(), flush=True)

    # -- preparation -------------------------------------------------------------------------

    def _character(self, name: str, prepared: PreparedCharacter, rig: Rig,
                   fps_index: Optional[np.ndarray]) -> tuple[Character, np.ndarray, float]:
        n = native.load()
        centre, scale = n.compute_normalization(rig.full_rest)
        rest = torch.from_numpy(n.normalize(rig.rest, centre, scale))
        spread = rest[torch.from_numpy(fps_index)] if fps_index is not None else None
        char = Character(
            name=name, rest=rest, faces=torch.from_numpy(prepared.proxy_faces.astype(np.int64)),
            edge_index=torch.from_numpy(prepared.edge_index),
            gt_skinning=torch.from_numpy(rig.weights), spread_points=spread,
        )
        return char, np.asarray(centre), float(scale)

    def _entry(self, prepared: PreparedCharacter) -> _Entry:
        rig = prepared.rig
        n = native.load()
        rest = torch.from_numpy(n.normalize(rig.rest, prepared.centre, prepared.scale))
        fps = None
        if self.spread_samples > 0:
            fps = farthest_point_sampling(rest, self.spread_samples).numpy()
        char, _, _ = self._character(prepared.name, prepared, rig, fps)
        # A random pose rotates every joint except the anchor, its ancestors and roots.
        rotated = rig.parents >= 0
        j = rig.anchor
        while j >= 0:
            rotated[j] = False
            j = rig.parents[j]
        return _Entry(prepared, char, fps, bone_directions(rig), rotated)

    def _load_mocap(self, folder: Path, fps: float) -> None:
        """BVH files of `folder` and the humanoid entries their roles map onto (others listed in
        mocap_skipped with the reason)."""
        for path in sorted(folder.glob("*.bvh")):
            try:
                self.motions.append(mocap.load_motion(path, fps))
            except (ValueError, RuntimeError) as e:
                self.mocap_skipped.append({"file": path.name, "reason": str(e)})
        for i, e in enumerate(self.entries):
            if e.prepared.kind != "humanoid":
                self.mocap_skipped.append({"file": e.prepared.key,
                                           "reason": f"not humanoid ({e.prepared.kind})"})
                continue
            roles, reason = mocap.rig_roles(e.prepared.rig)
            if roles is None:
                self.mocap_skipped.append({"file": e.prepared.key, "reason": reason})
                continue
            self.mocap_rigs.append((i, roles))
            for m, motion in enumerate(self.motions):
                self.mocap_alignment[(i, m)] = mocap.rest_alignment(e.prepared.rig, roles, motion)

    # -- PoseDataset -------------------------------------------------------------------------

    def __len__(self) -> int:
        return self.length

    def summary(self) -> dict[str, object]:
        return {
            "source": "rigless_train.data:AssetDataset",
            "assets": str(self.assets_dir),
            "characters": [e.prepared.key for e in self.entries],
            "content_hashes": {e.prepared.key: e.prepared.content_hash[:16] for e in self.entries},
            "proxy_face_budget": self.proxy_face_budget,
            "pair_kinds": self.pair_kinds,
            "augment_probability": self.augment_probability,
            "pose_sigma": self.pose_sigma,
            "seed": self.seed,
        }

    def sample(self, index: int, seed: int) -> TrainingSample:
        rng = np.random.default_rng([self.seed, index, seed])
        kinds = list(self.pair_kinds)
        kind = kinds[int(rng.choice(len(kinds), p=[self.pair_kinds[k] for k in kinds]))]
        if kind == "proportions":
            sample = self._proportions(rng)
        elif kind == "mocap_pair":
            sample = self._mocap_pair(rng)
        else:
            sample = self._paired(rng, kind)
        if self.unpaired:
            u = int(rng.integers(len(self.entries)))
            sample.unpaired = self._maybe_augmented(rng, u)[0]
        return sample

    # -- sample kinds ------------------------------------------------------------------------

    def _random_rotvecs(self, rng: np.random.Generator, names: list[str]) -> dict[str, np.ndarray]:
        # Drawn in sorted-name order so two rigs of a group get the same rotation per joint.
        ordered = sorted(names)
        values = rng.normal(0.0, self.pose_sigma, size=(len(ordered), 3))
        return dict(zip(ordered, values))

    def _pose(self, rng: np.random.Generator, entry: _Entry, donors: list[int], use_clip: bool):
        """A pose spec usable on every rig of entry's group: ("clip", donor, clip, frame) or
        ("random", rotvecs)."""
        with_clips = [d for d in donors if self.entries[d].prepared.clips]
        if use_clip and with_clips:
            d = with_clips[int(rng.integers(len(with_clips)))]
            clips = self.entries[d].prepared.clips
            c = int(rng.integers(len(clips)))
            f = int(rng.integers(len(clips[c].times)))
            return ("clip", d, c, f)
        return ("random", self._random_rotvecs(rng, entry.prepared.rig.joint_names))

    def _posed(self, entry: _Entry, rig: Rig, pose, centre: np.ndarray, scale: float) -> torch.Tensor:
        if pose[0] == "clip":
            donor = self.entries[pose[1]]
            frame = donor.prepared.clips[pose[2]].local[pose[3]]
            local = clip_locals(rig, donor.prepared.rig, frame)
        elif pose[0] == "mocap":  # ("mocap", entry, roles, motion, frame)
            _, i, roles, m, f = pose
            motion = self.motions[m]
            # Bone-length copies keep the character's rest rotations: same alignment.
            local = mocap.retarget_locals(rig, roles, motion, motion.world[f],
                                          self.mocap_align_rest,
                                          alignment=self.mocap_alignment.get((i, m)))
        else:
            local = random_locals(rig, pose[1], entry.rotated)
        posed = skin(rig, anchor_locals(rig, local))
        return torch.from_numpy(native.load().normalize(posed, centre, scale))

    def _factors(self, rng: np.random.Generator, entry: _Entry,
                 ranges: dict[str, tuple[float, float]], min_change: float) -> dict[str, float]:
        present = set(g for g in entry.prepared.joint_groups if g)
        return {g: log_uniform(rng, lo, hi, min_change) for g, (lo, hi) in sorted(ranges.items())
                if g in present}

    def _variant(self, entry: _Entry, factors: dict[str, float], tag: str):
        """(Character, rig, centre, scale) of entry with bone-length factors (none: itself)."""
        p = entry.prepared
        if not factors:
            return entry.character, p.rig, p.centre, p.scale
        rig = scaled_rig(p.rig, p.joint_groups, factors, entry.directions)
        name = p.name + f" [{tag} " + " ".join(f"{g}×{f:.2f}" for g, f in factors.items()) + "]"
        char, centre, scale = self._character(name, p, rig, entry.fps_index)
        return char, rig, centre, scale

    def _maybe_augmented(self, rng: np.random.Generator, i: int):
        entry = self.entries[i]
        factors = {}
        if rng.random() < self.augment_probability:
            factors = self._factors(rng, entry, AUGMENT_RANGES, 0.0)
        return self._variant(entry, factors, "aug")

    def _paired(self, rng: np.random.Generator, kind: str) -> TrainingSample:
        groups = self.clip_groups if kind == "clip_pair" else self.paired_groups
        members = self.groups[groups[int(rng.integers(len(groups)))]]
        s, t = (members[int(k)] for k in rng.choice(len(members), size=2, replace=False))
        src, tgt = self.entries[s], self.entries[t]
        pose = self._pose(rng, src, members, use_clip=kind == "clip_pair")
        tgt_char, tgt_rig, tgt_centre, tgt_scale = self._maybe_augmented(rng, t)
        p = src.prepared
        return TrainingSample(
            source=src.character, source_posed=self._posed(src, p.rig, pose, p.centre, p.scale),
            target=tgt_char, target_posed=self._posed(tgt, tgt_rig, pose, tgt_centre, tgt_scale),
        )

    def _mocap_pair(self, rng: np.random.Generator) -> TrainingSample:
        m = int(rng.integers(len(self.motions)))
        f = int(rng.integers(self.motions[m].num_frames))
        a, b = rng.choice(len(self.mocap_rigs), size=2, replace=False)
        (s, s_roles), (t, t_roles) = self.mocap_rigs[int(a)], self.mocap_rigs[int(b)]
        src, tgt = self.entries[s], self.entries[t]
        tgt_char, tgt_rig, tgt_centre, tgt_scale = self._maybe_augmented(rng, t)
        p = src.prepared
        return TrainingSample(
            source=src.character,
            source_posed=self._posed(src, p.rig, ("mocap", s, s_roles, m, f), p.centre, p.scale),
            target=tgt_char,
            target_posed=self._posed(tgt, tgt_rig, ("mocap", t, t_roles, m, f), tgt_centre,
                                     tgt_scale),
        )

    def _proportions(self, rng: np.random.Generator) -> TrainingSample:
        i = self.scalable[int(rng.integers(len(self.scalable)))]
        entry = self.entries[i]
        ranges = PROPORTION_RANGES["humanoid" if entry.prepared.kind == "humanoid" else "animal"]
        src_factors = self._factors(rng, entry, ranges, 0.08) if rng.random() < 0.5 else {}
        tgt_factors = self._factors(rng, entry, ranges, 0.08)
        pose = self._pose(rng, entry, [i], use_clip=rng.random() < 0.5)
        s_char, s_rig, s_centre, s_scale = self._variant(entry, src_factors, "copy")
        t_char, t_rig, t_centre, t_scale = self._variant(entry, tgt_factors, "copy")
        return TrainingSample(
            source=s_char, source_posed=self._posed(entry, s_rig, pose, s_centre, s_scale),
            target=t_char, target_posed=self._posed(entry, t_rig, pose, t_centre, t_scale),
        )

    # -- report ------------------------------------------------------------------------------

    def _report(self) -> dict[str, Any]:
        group_names = {g: f"g{k}" for k, g in enumerate(sorted(self.groups))}
        chars = []
        for e in self.entries:
            p = e.prepared
            chars.append({
                "file": p.key, "vertices": int(len(p.rig.full_rest)), "faces": int(len(p.faces)),
                "proxy_vertices": int(len(p.rig.rest)), "proxy_faces": int(len(p.proxy_faces)),
                "joints": len(p.rig.joint_names), "clips": len(p.clips),
                "frames": int(sum(len(c.times) for c in p.clips)), "skeleton": p.skeleton,
                "group_size": len(self.groups[p.skeleton]), "kind": p.kind,
                "anchor": p.rig.joint_names[p.rig.anchor], "reparented": p.reparented,
                "bone_groups": sorted(set(g for g in p.joint_groups if g)),
            })  # fmt: skip
        return {
            "assets": str(self.assets_dir),
            "load_seconds": round(self.load_seconds, 3),
            "cache_hits": self.cache_hits,
            "proxy_face_budget": self.proxy_face_budget,
            "characters": chars,
            "groups": {g: [self.entries[i].prepared.key for i in m] for g, m in self.groups.items()},
            "paired_groups": len(self.paired_groups),
            "clips": sum(c["clips"] for c in chars),
            "frames": sum(c["frames"] for c in chars),
            "pair_kinds": self.pair_kinds,
            "dropped_pair_kinds": self.dropped_kinds,
            "augment_probability": self.augment_probability,
            "unpaired": self.unpaired,
            "skipped": self.skipped,
            "mocap": {
                "motions": {m.name: m.num_frames for m in self.motions},
                "align_rest": self.mocap_align_rest,
                "characters": [self.entries[i].prepared.key for i, _ in self.mocap_rigs],
                "skipped": self.mocap_skipped,
            },
            "not_used": ({} if self.motions else
                         {"mocap-bvh": "mocap_pair probability 0 (docs/training-data.md)"}),
        }

    def report_text(self) -> str:
        r = self.report
        lines = [f"AssetDataset: {len(r['characters'])} characters, {len(r['groups'])} skeletons "
                 f"({r['paired_groups']} with partners), {r['clips']} clips, {r['frames']} frames; "
                 f"loaded in {r['load_seconds']:.2f} s ({r['cache_hits']} from cache)",
                 "  pair kinds: " + ", ".join(f"{k} {p:.2f}" for k, p in r["pair_kinds"].items())
                 + f"; augmentation p {r['augment_probability']}"]
        for c in r["characters"]:
            lines.append(f"  {c['file']}: {c['vertices']} v, proxy {c['proxy_faces']} f, "
                         f"{c['joints']} joints, {c['clips']} clips, group {c['skeleton']} "
                         f"({c['group_size']}), {c['kind']}")
        for s in r["skipped"]:
            lines.append(f"  SKIPPED {s['file']}: {s['reason']}")
        if r["mocap"]["motions"]:
            lines.append("  mocap: " + ", ".join(f"{k} ({v} frames)"
                                                 for k, v in r["mocap"]["motions"].items())
                         + f" on {len(r['mocap']['characters'])} humanoids")
            for s in r["mocap"]["skipped"]:
                if not s["reason"].startswith("not humanoid"):
                    lines.append(f"  MOCAP SKIPPED {s['file']}: {s['reason']}")
        return "\n".join(lines)


def make_asset_dataset(**kwargs: Any) -> AssetDataset:
    """Factory for train.py's {"kind": "rigless_train.data:make_asset_dataset", ...}."""
    return AssetDataset(**kwargs)
