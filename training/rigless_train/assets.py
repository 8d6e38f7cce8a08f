"""Loading and preparing the rigged characters of ../shared/assets for training.

A prepared character holds everything sampling needs, as numpy arrays: the full rest mesh and
weights, the proxy at the configured face budget (rigless_native.build_proxy), the proxy's
weights (proxy vertices are original vertices, so their weights are copied exactly), the
one-ring graph of the proxy (C++), the normalisation of the full rest mesh (C++), the posing
hierarchy and the clips pre-sampled as local transforms. Preparing is cached per file in
<cache_dir>/prepared-v<FORMAT>/ keyed by the file's SHA-256, the face budget and the sampling
settings, so a restart only unpickles.
"""

from __future__ import annotations

import hashlib
import pickle
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np

from rigless_train import native
from rigless_train.poses import Rig, bone_group

# Bump when the prepared data changes meaning (invalidates every cache entry).
FORMAT = 3  # 3: proxies from meshopt_simplify (core/preprocess/proxy.h)
CHARACTER_SUFFIXES = (".glb", ".gltf")
# Limb ends skinned to joints that hang under the armature instead of the limb (Quaternius IK
# feet): re-parented to the nearest joint of the body for posing (../shared/eval/dev/README.md).
_DETACHED_NAME = re.compile(r"ik|foot", re.IGNORECASE)


@dataclass
class Clip:
    name: str
    times: np.ndarray  # F seconds
    local: np.ndarray  # F×J×4×4 local transforms in the posing hierarchy


@dataclass
class PreparedCharacter:
    key: str  # path relative to the assets folder, e.g. "kaykit-adventurers/Knight.glb"
    content_hash: str
    rig: Rig
    faces: np.ndarray  # full mesh M×3 int32
    proxy_faces: np.ndarray  # P faces ×3 int32
    proxy_to_original: np.ndarray  # P int32
    proxy_identity: bool
    edge_index: np.ndarray  # 2×E int64 (C++ graph of the proxy, sorted by receiver)
    centre: np.ndarray  # 3, normalisation of the full rest mesh
    scale: float
    skeleton: str  # hash of the (joint, parent) name pairs of the file's own hierarchy
    file_parents: np.ndarray  # J int32 in the file's hierarchy (posing order)
    reparented: dict[str, str]  # joint → new parent, for posing
    clips: list[Clip]
    joint_groups: list[Optional[str]] = field(default_factory=list)
    load_seconds: float = 0.0

    @property
    def name(self) -> str:
        return self.key.rsplit(".", 1)[0]

    @property
    def kind(self) -> str:
        """"humanoid" (upright: taller than deep, with legs), "animal" or "other" (no bone
        group recognised); picks the proportion ranges (joint names alone mislead: 0 A.D.
        horses have "upperarm" front legs)."""
        groups = set(g for g in self.joint_groups if g)
        if not groups:
            return "other"
        extent = self.rig.full_rest.max(axis=0) - self.rig.full_rest.min(axis=0)
        return "humanoid" if "arms" in groups and extent[1] > extent[2] else "animal"


def file_hash(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def skeleton_hash(names: list[str], parents: np.ndarray) -> str:
    pairs = sorted(f"{n}<{names[p] if p >= 0 else ''}" for n, p in zip(names, parents))
    return hashlib.sha256("\n".join(pairs).encode()).hexdigest()[:8]


def _descendants(parents: np.ndarray, j: int) -> set[int]:
    out = {j}
    for k in range(len(parents)):
        if parents[k] in out:
            out.add(k)
    return out


def _detached(names: list[str], parents: np.ndarray, weights: np.ndarray) -> list[int]:
    """Weighted limb ends hanging outside the body (Quaternius IK feet): name matches
    _DETACHED_NAME, the subtree is weighted, no ancestor is, and other joints are."""
    weighted = weights.sum(axis=0) > 0
    out = []
    for k in range(len(names)):
        if not _DETACHED_NAME.search(names[k]):
            continue
        subtree = _descendants(parents, k)
        if not any(weighted[s] for s in subtree):
            continue
        a, has_weighted_ancestor = parents[k], False
        while a >= 0:
            has_weighted_ancestor |= bool(weighted[a])
            a = parents[a]
        outside = [j for j in range(len(names)) if weighted[j] and j not in subtree]
        if not has_weighted_ancestor and outside:
            out.append(k)
    return out


def _anchor(parents: np.ndarray, weights: np.ndarray, detached: list[int]) -> int:
    """The first joint, from the most weighted root down, that is weighted or has two children
    with weighted subtrees (detached limb ends ignored)."""
    j_count = len(parents)
    own = weights.sum(axis=0).astype(np.float64)
    for k in detached:
        for s in _descendants(parents, k):
            own[s] = 0.0
    subtree_weight = own.copy()
    children: list[list[int]] = [[] for _ in range(j_count)]
    for j in range(j_count - 1, -1, -1):
        if parents[j] >= 0:
            subtree_weight[parents[j]] += subtree_weight[j]
            children[parents[j]].insert(0, j)
    roots = [j for j in range(j_count) if parents[j] < 0]
    j = max(roots, key=lambda r: subtree_weight[r])
    while own[j] == 0:
        weighted_children = [c for c in children[j] if subtree_weight[c] > 0]
        if len(weighted_children) != 1:
            break
        j = weighted_children[0]
    return j


def _posing_hierarchy(names, parents, rest_world, detached, anchor):
    """(new parents, {joint: new parent}): each detached limb end re-parented to the nearest
    joint (rest positions) of the anchor's subtree outside it."""
    parents = parents.copy()
    excluded = set()
    for k in detached:
        excluded |= _descendants(parents, k)
    body = [c for c in _descendants(parents, anchor) if c not in excluded and c != anchor]
    moved: dict[str, str] = {}
    for k in detached:
        if not body:
            continue
        dist = [np.linalg.norm(rest_world[c, :3, 3] - rest_world[k, :3, 3]) for c in body]
        new_parent = body[int(np.argmin(dist))]
        parents[k] = new_parent
        moved[names[k]] = names[new_parent]
    return parents, moved


def _topological_order(parents: np.ndarray) -> np.ndarray:
    order: list[int] = []
    placed = set()
    while len(order) < len(parents):
        for j in range(len(parents)):
            if j not in placed and (parents[j] < 0 or parents[j] in placed):
                order.append(j)
                placed.add(j)
    return np.array(order)


def prepare_character(path: Path, key: str, content_hash: str, max_faces: int,
                      clip_fps: float, max_clip_frames: int) -> PreparedCharacter:
    """Loads and prepares one file (see module docstring). Raises ValueError/RuntimeError with
    the core's message when the file cannot be used."""
    n = native.load()
    c = n.load_character(str(path))
    names = list(c.joint_names)
    file_parents = np.asarray(c.parents, dtype=np.int32)
    weights = np.asarray(c.weights, dtype=np.float32)
    inverse_bind = np.asarray(c.inverse_bind)
    rest_world = np.linalg.inv(inverse_bind.astype(np.float64))
    detached = _detached(names, file_parents, weights)
    anchor = _anchor(file_parents, weights, detached)
    pose_parents, moved = _posing_hierarchy(names, file_parents, rest_world, detached, anchor)
    # Parents first, as WorldTransforms requires.
    order = _topological_order(pose_parents)
    inverse_order = np.empty_like(order)
    inverse_order[order] = np.arange(len(order))

    def reorder_parents(p: np.ndarray) -> np.ndarray:
        return np.array([inverse_order[p[j]] if p[j] >= 0 else -1 for j in order], np.int32)

    parents = reorder_parents(pose_parents)
    rest_world = rest_world[order]
    rest_local = np.empty_like(rest_world)
    for j in range(len(order)):
        q = parents[j]
        rest_local[j] = rest_world[j] if q < 0 else np.linalg.inv(rest_world[q]) @ rest_world[j]

    clips = []
    for ci, (name, start, duration) in enumerate(
        zip(c.clip_names, c.clip_starts, c.clip_durations)
    ):
        frames = int(np.clip(round(duration * clip_fps) + 1, 1, max_clip_frames))
        times = start + np.linspace(0.0, duration, frames) if frames > 1 else np.array([start])
        local = np.empty((frames, len(order), 4, 4), np.float32)
        for f, t in enumerate(times):
            file_world = c.world_transforms(c.sample_clip_local(ci, float(t))).astype(np.float64)
            world = file_world[order]
            for j in range(len(order)):
                q = parents[j]
                local[f, j] = world[j] if q < 0 else np.linalg.inv(world[q]) @ world[j]
        clips.append(Clip(name, times, local))

    full_rest = np.asarray(c.rest_vertices, np.float32)
    faces = np.asarray(c.faces, np.int32)
    proxy = n.build_proxy(full_rest, faces, max_faces=max_faces)
    to_original = np.asarray(proxy.to_original)
    weights = weights[:, order]
    centre, scale = n.compute_normalization(full_rest)
    rig = Rig(
        joint_names=[names[j] for j in order], parents=parents,
        rest_local=rest_local.astype(np.float32), inverse_bind=inverse_bind[order],
        anchor=int(inverse_order[anchor]), rest=np.asarray(proxy.vertices, np.float32),
        weights=np.ascontiguousarray(weights[to_original]), full_rest=full_rest,
        full_weights=np.ascontiguousarray(weights),
    )  # fmt: skip
    proxy_faces = np.asarray(proxy.faces, np.int32)
    return PreparedCharacter(
        key=key, content_hash=content_hash, rig=rig, faces=faces, proxy_faces=proxy_faces,
        proxy_to_original=to_original, proxy_identity=bool(proxy.identity),
        edge_index=n.graph_edges(len(rig.rest), proxy_faces), centre=np.asarray(centre),
        scale=float(scale), skeleton=skeleton_hash(names, file_parents),
        file_parents=reorder_parents(file_parents), reparented=moved, clips=clips,
        joint_groups=[bone_group(nm) for nm in rig.joint_names],
    )  # fmt: skip


def load_prepared(path: Path, key: str, cache_dir: Optional[Path], max_faces: int,
                  clip_fps: float, max_clip_frames: int) -> tuple[PreparedCharacter, bool]:
    """(prepared character, whether it came from the cache)."""
    content_hash = file_hash(path)
    cache_file = None
    if cache_dir is not None:
        stem = re.sub(r"[^A-Za-z0-9_.-]", "_", key)
        cache_file = (cache_dir / f"prepared-v{FORMAT}" /
                      f"{stem}-{content_hash[:16]}-f{max_faces}-fps{clip_fps:g}-{max_clip_frames}.pkl")
        if cache_file.exists():
            with open(cache_file, "rb") as f:
                return pickle.load(f), True
    prepared = prepare_character(path, key, content_hash, max_faces, clip_fps, max_clip_frames)
    if cache_file is not None:
        cache_file.parent.mkdir(parents=True, exist_ok=True)
        tmp = cache_file.with_suffix(".tmp")
        with open(tmp, "wb") as f:
            pickle.dump(prepared, f, protocol=pickle.HIGHEST_PROTOCOL)
        tmp.replace(cache_file)
    return prepared, False


def character_files(assets_dir: Path) -> list[Path]:
    return sorted(p for p in assets_dir.rglob("*") if p.suffix.lower() in CHARACTER_SUFFIXES)
