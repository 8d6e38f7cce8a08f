"""Posing prepared rigs: local transforms from clips or random rotations, bone-length changes.

All transforms are 4×4 float32 numpy arrays (J×4×4 per skeleton); forward kinematics and LBS
are the C++ core's (rigless_native.world_transforms / skin_vertices). A rig here is in its
*posing* hierarchy (rigless_train.assets: IK limb ends re-parented to their limb), so changed
rotations and bone lengths carry every weighted joint along.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Optional

import numpy as np

from rigless_train import native

# Bone groups whose lengths proportions/augmentation change, matched on lower-case joint names
# (first match wins; "armature" is stripped first so that it does not read as an arm).
BONE_GROUP_PATTERNS: tuple[tuple[str, str], ...] = (
    ("legs", r"leg|thigh|calf|shin|knee|femur"),
    ("arms", r"arm|elbow"),
    ("head", r"head"),
    ("neck", r"neck"),
    ("tail", r"tail"),
    ("spine", r"spine|chest|torso|^back|body"),
)
# Groups scaled uniformly about the joint; the others stretch along the bone.
UNIFORM_GROUPS = frozenset({"head"})

# Log-uniform factor ranges per rig kind, those of ../shared/eval/dev (proportions cases).
PROPORTION_RANGES: dict[str, dict[str, tuple[float, float]]] = {
    "humanoid": {"legs": (0.6, 1.5), "arms": (0.7, 1.3), "head": (0.6, 2.0),
                 "spine": (0.8, 1.3), "neck": (0.8, 1.3)},
    "animal": {"legs": (0.6, 1.5), "neck": (0.6, 1.6), "head": (0.6, 2.0),
               "spine": (0.8, 1.3), "tail": (0.5, 1.5), "arms": (0.6, 1.5)},
}  # fmt: skip
# docs/network.md part-scaling augmentation (head ×[0.5,3], arms ×[0.7,1], legs ×[0.5,1.5]).
AUGMENT_RANGES: dict[str, tuple[float, float]] = {
    "head": (0.5, 3.0), "arms": (0.7, 1.0), "legs": (0.5, 1.5)}  # fmt: skip


def bone_group(name: str) -> Optional[str]:
    lower = name.lower().replace("armature", "")
    for group, pattern in BONE_GROUP_PATTERNS:
        if re.search(pattern, lower):
            return group
    return None


def rotation_matrices(rotvecs: np.ndarray) -> np.ndarray:
    """J×3 rotation vectors → J×3×3 rotation matrices (Rodrigues)."""
    angle = np.linalg.norm(rotvecs, axis=1)
    k = rotvecs / np.maximum(angle, 1e-12)[:, None]
    kx = np.zeros((len(rotvecs), 3, 3))
    kx[:, 0, 1], kx[:, 0, 2], kx[:, 1, 2] = -k[:, 2], k[:, 1], -k[:, 0]
    kx -= kx.transpose(0, 2, 1)
    s, c = np.sin(angle)[:, None, None], np.cos(angle)[:, None, None]
    return np.eye(3) + s * kx + (1 - c) * (kx @ kx)


@dataclass
class Rig:
    """The posing data of one character (or of a copy with changed bone lengths).

    rest / weights: the PROXY rest vertices (P×3, asset units) and their skin weights (P×J);
    full_rest / full_weights: the same for the original mesh (used for normalisation and
    evaluation). Joints are in posing order (parents first)."""

    joint_names: list[str]
    parents: np.ndarray  # J int32, posing hierarchy
    rest_local: np.ndarray  # J×4×4
    inverse_bind: np.ndarray  # J×4×4
    anchor: int  # joint kept at its rest position (root motion removed)
    rest: np.ndarray  # P×3 float32
    weights: np.ndarray  # P×J float32
    full_rest: np.ndarray  # N×3 float32
    full_weights: np.ndarray  # N×J float32

    @property
    def rest_world(self) -> np.ndarray:
        return np.linalg.inv(self.inverse_bind.astype(np.float64)).astype(np.float32)


def anchor_locals(rig: Rig, local: np.ndarray) -> np.ndarray:
    """World transforms of `local` (J×4×4) translated so the anchor stays at its rest spot."""
    n = native.load()
    world = n.world_transforms(rig.parents, local.astype(np.float32))
    rest_anchor = rig.rest_world[rig.anchor, :3, 3]
    world[:, :3, 3] += rest_anchor - world[rig.anchor, :3, 3]
    return world


def skin(rig: Rig, world: np.ndarray, full: bool = False) -> np.ndarray:
    n = native.load()
    if full:
        return n.skin_vertices(rig.full_rest, rig.full_weights, rig.inverse_bind, world)
    return n.skin_vertices(rig.rest, rig.weights, rig.inverse_bind, world)


def random_locals(rig: Rig, rotvecs: dict[str, np.ndarray], rotated: np.ndarray) -> np.ndarray:
    """rest_local_j · R(rotvec_j) for joints with rotated[j] (J bool), rest elsewhere."""
    local = rig.rest_local.astype(np.float64).copy()
    idx = np.nonzero(rotated)[0]
    if len(idx):
        rv = np.stack([rotvecs[rig.joint_names[j]] for j in idx])
        local[idx, :3, :3] = local[idx, :3, :3] @ rotation_matrices(rv)
    return local.astype(np.float32)


def clip_locals(rig: Rig, donor: Rig, donor_frame: np.ndarray) -> np.ndarray:
    """Locals of `rig` playing a frame of `donor`'s clip (donor_frame: J_donor×4×4 locals in
    the donor's posing hierarchy; same joint names). Non-root joints take the donor's local
    rotation and add the donor's translation change to their own rest offset; roots take the
    donor's rotation change from rest (applied in world), so a rig playing its own clip
    reproduces the clip exactly."""
    index = {name: j for j, name in enumerate(donor.joint_names)}
    src = np.array([index[name] for name in rig.joint_names])
    frame = donor_frame[src].astype(np.float64)
    d_rest = donor.rest_local[src].astype(np.float64)
    local = rig.rest_local.astype(np.float64).copy()
    roots = rig.parents < 0
    local[~roots, :3, :3] = frame[~roots, :3, :3]
    local[~roots, :3, 3] += frame[~roots, :3, 3] - d_rest[~roots, :3, 3]
    delta = frame[roots, :3, :3] @ np.linalg.inv(d_rest[roots, :3, :3])
    local[roots, :3, :3] = delta @ local[roots, :3, :3]
    return local.astype(np.float32)


def bone_directions(rig: Rig) -> np.ndarray:
    """J×3 unit direction of each joint's bone (towards its child with the largest subtree;
    towards its weighted vertices' centroid for a leaf), zero where undefined."""
    world = rig.rest_world[:, :3, 3].astype(np.float64)
    j_count = len(rig.parents)
    size = np.ones(j_count)
    for j in range(j_count - 1, -1, -1):
        if rig.parents[j] >= 0:
            size[rig.parents[j]] += size[j]
    main_child = np.full(j_count, -1)
    for j in range(j_count):
        p = rig.parents[j]
        if p >= 0 and (main_child[p] < 0 or size[j] > size[main_child[p]]):
            main_child[p] = j
    out = np.zeros((j_count, 3))
    mass = rig.full_weights.sum(axis=0)
    centroid = (rig.full_weights.T @ rig.full_rest.astype(np.float64)) / np.maximum(mass, 1e-12)[:, None]
    for j in range(j_count):
        target = world[main_child[j]] if main_child[j] >= 0 else (centroid[j] if mass[j] > 0 else None)
        if target is None:
            continue
        d = target - world[j]
        length = np.linalg.norm(d)
        if length > 1e-9:
            out[j] = d / length
    return out


def scaled_rig(rig: Rig, joint_groups: list[Optional[str]], factors: dict[str, float],
               directions: np.ndarray) -> Rig:
    """A copy of `rig` with bone lengths changed: joint j of group g gets the map
    A_j(x) = p'_j + L_j (x − p_j), L_j = I + (f_g − 1) d_j d_jᵀ (uniform f_g I for UNIFORM_GROUPS);
    children's rest positions follow their parent's map; the new rest mesh is the linear blend of
    the A_j with the original weights, shifted so its lowest point stays on the original floor.
    Rest rotations are unchanged, so the same local rotations pose both rigs alike."""
    n = native.load()
    rest_world = rig.rest_world.astype(np.float64)
    p = rest_world[:, :3, 3]
    j_count = len(rig.parents)
    linear = np.repeat(np.eye(3)[None], j_count, axis=0)
    for j, g in enumerate(joint_groups):
        f = factors.get(g) if g is not None else None
        if f is None:
            continue
        if g in UNIFORM_GROUPS:
            linear[j] = f * np.eye(3)
        else:
            d = directions[j]
            linear[j] = np.eye(3) + (f - 1.0) * np.outer(d, d)
    new_p = p.copy()
    for j in range(j_count):
        q = rig.parents[j]
        if q >= 0:
            new_p[j] = new_p[q] + linear[q] @ (p[j] - p[q])
    maps = np.repeat(np.eye(4)[None], j_count, axis=0)
    maps[:, :3, :3] = linear
    maps[:, :3, 3] = new_p - np.einsum("jab,jb->ja", linear, p)
    identity = np.repeat(np.eye(4, dtype=np.float32)[None], j_count, axis=0)
    maps32 = maps.astype(np.float32)
    full = n.skin_vertices(rig.full_rest, rig.full_weights, identity, maps32)
    proxy = n.skin_vertices(rig.rest, rig.weights, identity, maps32)
    floor = float(rig.full_rest[:, 1].min()) - float(full[:, 1].min())
    full[:, 1] += floor
    proxy[:, 1] += floor
    new_p[:, 1] += floor
    new_world = rest_world.copy()
    new_world[:, :3, 3] = new_p
    new_local = np.empty_like(new_world)
    for j in range(j_count):
        q = rig.parents[j]
        new_local[j] = new_world[j] if q < 0 else np.linalg.inv(new_world[q]) @ new_world[j]
    return Rig(
        joint_names=rig.joint_names, parents=rig.parents,
        rest_local=new_local.astype(np.float32),
        inverse_bind=np.linalg.inv(new_world).astype(np.float32), anchor=rig.anchor,
        rest=proxy, weights=rig.weights, full_rest=full, full_weights=rig.full_weights,
    )  # fmt: skip


def log_uniform(rng: np.random.Generator, lo: float, hi: float, min_change: float = 0.0) -> float:
    """A factor log-uniform in [lo, hi], at least `min_change` away from 1 (redrawn, ≤ 32×)."""
    value = 1.0
    for _ in range(32):
        value = math.exp(rng.uniform(math.log(lo), math.log(hi)))
        if abs(value - 1.0) >= min_change:
            break
    return value
