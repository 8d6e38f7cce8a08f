"""BVH motion capture retargeted onto the humanoid rigs by canonical joint roles.

Roles ("hips", "spine", "chest", "neck", "head", and per side "shoulder", "upper_arm",
"forearm", "hand", "upper_leg", "lower_leg", "foot", "toes") are found from joint names plus
the hierarchy, the same way for BVH skeletons and for rigs (match_roles):
  - hips: the BVH root / the rig's anchor joint (rigless_train.assets: hips, pelvis, Body...);
  - limbs: joints below the hips whose name has a side (left/right, .l/_L/-left...) and a limb
    word (arm, elbow, shoulder, clavicle, collar, hand, wrist / leg, thigh, knee, shin, calf,
    hip, foot, ankle, toe), IK/control/helper joints excluded; the chain from the shallowest
    one down is split at the named elbow/knee (forearm, lowerarm, elbow / knee, shin, calf,
    lowerleg, or a "leg" joint under an upleg/thigh/hip joint: CMU LeftLeg, 0 A.D. leg_L); the
    joint above it is the upper arm/leg, the one above that the clavicle (CMU LeftShoulder,
    Boxing LeftCollar). Chains without such a name (CesiumMan's numbered joints, Kenney's and
    Minetest's one-bone limbs) are read top down as upper, lower, hand/foot, toes;
  - chest: the lowest common ancestor of the two upper arms; spine: the first joint strictly
    between hips and chest (preferring spine/ab/torso names); neck: the shallowest "neck" joint
    above the head; head: the shallowest "head" joint, else the last neck joint (BCN_Epileptic,
    CesiumMan, whose "head" joints are not in the body's hierarchy or not named).
A skeleton is usable when REQUIRED_ROLES are all found (the chest may be the hips joint itself:
Minetest's Body carries legs, arms and head).

Retargeting (retarget_locals) uses world-space rotation deltas: for a BVH frame f, each role's
delta D = R_f · R_rest⁻¹ (world rotations of the mapped BVH joint at f and with all channels
zero, the BVH's T-pose offsets) is applied to the rig joint's rest world transform,
W = D · A · W_rest; joints without a role keep their rest local transform (they follow their
parent); root translation is removed by the caller (poses.anchor_locals keeps the anchor at
rest, as the eval set does), and by default the hips' heading (rotation about +Y) is removed
from every delta so the character keeps facing +Z.

A is the rest alignment. With align_rest=False, A = I: a frame with zero rotations gives the
rig's own rest pose, but rigs whose rest is an A-pose (0 A.D., CesiumMan, BCN_Epileptic:
arms 30-70° below horizontal) or whose legs are straight while the CMU rest has them splayed
20° get every limb offset by the difference between the two rests. With align_rest=True
(default), A is the smallest rotation taking the rig's rest bone direction of the role (towards
its child role joint; towards its weighted vertices for rig leaf bones) onto the BVH's rest
bone direction, so posed rig bones point where the BVH bones point (roles without a BVH child,
head and hands, take their parent role's A). Twist about the bone is not aligned (a rest
twist difference between the skeletons stays). measure_plausibility reports the mean angle
between rig and BVH bone directions for both modes.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from rigless_train import native
from rigless_train.poses import Rig, bone_directions

SIDES = ("l", "r")
CENTRE_ROLES = ("hips", "spine", "chest", "neck", "head")
ARM_ROLES = ("shoulder", "upper_arm", "forearm", "hand")
LEG_ROLES = ("upper_leg", "lower_leg", "foot", "toes")
ROLES: tuple[str, ...] = CENTRE_ROLES + tuple(
    f"{r}_{s}" for s in SIDES for r in ARM_ROLES + LEG_ROLES)
# A usable skeleton (BVH or rig) has all of these.
REQUIRED_ROLES = ("hips", "chest", "head", "upper_arm_l", "upper_arm_r", "upper_leg_l",
                  "upper_leg_r")
# The roles a role's bone points to (first one found at a distinct position wins).
_CHILD_ROLES: dict[str, tuple[str, ...]] = {
    "spine": ("chest", "neck", "head"), "chest": ("neck", "head"), "neck": ("head",),
}  # fmt: skip
# The role whose rest alignment a role without a bone direction takes.
_PARENT_ROLE: dict[str, str] = {"spine": "hips", "chest": "spine", "neck": "chest", "head": "neck"}
for _s in SIDES:
    _CHILD_ROLES.update({
        f"shoulder_{_s}": (f"upper_arm_{_s}",), f"upper_arm_{_s}": (f"forearm_{_s}", f"hand_{_s}"),
        f"forearm_{_s}": (f"hand_{_s}",), f"upper_leg_{_s}": (f"lower_leg_{_s}", f"foot_{_s}"),
        f"lower_leg_{_s}": (f"foot_{_s}",), f"foot_{_s}": (f"toes_{_s}",),
    })  # fmt: skip
    _PARENT_ROLE.update({
        f"shoulder_{_s}": "chest", f"upper_arm_{_s}": f"shoulder_{_s}",
        f"forearm_{_s}": f"upper_arm_{_s}", f"hand_{_s}": f"forearm_{_s}",
        f"upper_leg_{_s}": "hips", f"lower_leg_{_s}": f"upper_leg_{_s}",
        f"foot_{_s}": f"lower_leg_{_s}", f"toes_{_s}": f"foot_{_s}",
    })  # fmt: skip

_SIDE = {"l": re.compile(r"left|(?<![a-z])l(?![a-z])"),
         "r": re.compile(r"right|(?<![a-z])r(?![a-z])")}  # fmt: skip
_ARM = re.compile(r"arm|elbow|shoulder|clavicle|collar|hand|wrist")
_LEG = re.compile(r"leg|thigh|knee|shin|calf|hip|foot|ankle|toe")
_HELPER = re.compile(r"(?<![a-z])ik|ik(?![a-z])|goal|control|roll|null|slot|twist|pole|target|"
                     r"rot(?![a-z])")
_ELBOW = re.compile(r"forearm|lower_?arm|elbow")
_KNEE = re.compile(r"knee|shin|calf|lower_?leg")
_UPPER_LEG = re.compile(r"up_?leg|upper_?leg|thigh|hip")
_CLAVICLE = re.compile(r"clavicle|collar")


def _lower(name: str) -> str:
    return name.lower().replace("armature", "")


def _subtree(parents: np.ndarray, root: int) -> list[int]:
    """root and its descendants, sorted (any joint order: BVH and posing orders differ)."""
    inside = {root}
    changed = True
    while changed:
        changed = False
        for j in range(len(parents)):
            if j not in inside and parents[j] in inside:
                inside.add(j)
                changed = True
    return sorted(inside)


def _depths(parents: np.ndarray) -> np.ndarray:
    depth = np.zeros(len(parents), int)
    for j in range(len(parents)):
        k = parents[j]
        while k >= 0:
            depth[j] += 1
            k = parents[k]
    return depth


def _ancestors(parents: np.ndarray, j: int) -> list[int]:
    out = []
    while j >= 0:
        out.append(j)
        j = int(parents[j])
    return out


def _chain(members: list[int], parents: np.ndarray, depth: np.ndarray) -> list[int]:
    """The chain from the shallowest member down through members (child with most members
    below it first)."""
    if not members:
        return []
    member = set(members)
    below = {m: sum(1 for k in members if m in _ancestors(parents, k)) for m in members}
    chain = [min(members, key=lambda m: (depth[m], m))]
    while True:
        children = [k for k in member if parents[k] == chain[-1]]
        if not children:
            return chain
        chain.append(max(children, key=lambda k: (below[k], -k)))


def _is_split(i: int, lower: list[str], arm: bool) -> bool:
    """Whether chain joint i (lower-case names) is the named elbow/knee."""
    if arm:
        return bool(_ELBOW.search(lower[i]))
    return bool(_KNEE.search(lower[i])) or (
        i > 0 and "leg" in lower[i] and not _UPPER_LEG.search(lower[i])
        and bool(_UPPER_LEG.search(lower[i - 1])))


def _limb_roles(chain: list[int], names: list[str], arm: bool) -> dict[str, int]:
    """Role (without side) → joint for one limb chain (top down)."""
    lower = [_lower(names[j]) for j in chain]
    split = next((i for i in range(len(chain)) if _is_split(i, lower, arm)), None)
    if split is None:  # unnamed or one-bone limb: read top down (a leading clavicle skipped)
        split = 2 if arm and len(chain) > 1 and _CLAVICLE.search(lower[0]) else 1
    if split < 1:  # the named elbow/knee tops the chain: no upper bone
        return {}
    offsets = ({-2: "shoulder", -1: "upper_arm", 0: "forearm", 1: "hand"} if arm else
               {-1: "upper_leg", 0: "lower_leg", 1: "foot", 2: "toes"})
    return {role: chain[split + o] for o, role in offsets.items() if 0 <= split + o < len(chain)}


def match_roles(names: list[str], parents: np.ndarray, hips: int) -> dict[str, int]:
    """role → joint index for the skeleton (names, parents: J, -1 for roots) whose hips joint is
    `hips` (see module docstring). Roles that are not found are absent."""
    parents = np.asarray(parents)
    depth = _depths(parents)
    body = _subtree(parents, hips)
    lower = {j: _lower(names[j]) for j in body}
    roles: dict[str, int] = {"hips": hips}
    for s in SIDES:
        for arm, pattern in ((True, _ARM), (False, _LEG)):
            members = [j for j in body if j != hips and _SIDE[s].search(lower[j])
                       and pattern.search(lower[j]) and not _HELPER.search(lower[j])
                       and (arm or not _ARM.search(lower[j]))]  # arm words win over leg words
            limb = _limb_roles(_chain(members, parents, depth), names, arm)
            roles.update({f"{k}_{s}": j for k, j in limb.items()})
    centre = [j for j in body if not _SIDE["l"].search(lower[j])
              and not _SIDE["r"].search(lower[j]) and not _HELPER.search(lower[j])]
    if "upper_arm_l" in roles and "upper_arm_r" in roles:
        a = _ancestors(parents, roles["upper_arm_l"])
        b = set(_ancestors(parents, roles["upper_arm_r"]))
        common = next((k for k in a if k in b), None)
        if common is not None and hips in _ancestors(parents, common):
            roles["chest"] = common
    heads = sorted((j for j in centre if "head" in lower[j]), key=lambda j: (depth[j], j))
    necks = sorted((j for j in centre if "neck" in lower[j]), key=lambda j: (depth[j], j))
    if "chest" in roles:
        below_chest = set(_subtree(parents, roles["chest"]))
        heads = [j for j in heads if j in below_chest]
        necks = [j for j in necks if j in below_chest]
    if heads:
        roles["head"] = heads[0]
        above = [j for j in necks if j in _ancestors(parents, heads[0])]
        if above:
            roles["neck"] = above[0]
    elif necks:
        # The last joint of the neck chain is the head (its children are face joints).
        chain = _chain(necks, parents, depth)
        roles["head"] = chain[-1]
        if len(chain) > 1:
            roles["neck"] = chain[0]
    if "chest" in roles and roles["chest"] != hips:
        path = _ancestors(parents, roles["chest"])
        inner = path[1:path.index(hips)] if hips in path else []
        inner.reverse()  # hips side first
        named = [j for j in inner if re.search(r"spine|(?<![a-z])ab|torso|body", lower[j])]
        if named or inner:
            roles["spine"] = (named or inner)[0]
    return roles


def missing_roles(roles: dict[str, int]) -> list[str]:
    return [r for r in REQUIRED_ROLES if r not in roles]


@dataclass
class Motion:
    """One BVH file with its role map and every frame's world transforms."""

    name: str  # file name, e.g. "01_01.bvh"
    joint_names: list[str]
    parents: np.ndarray  # J int32
    frame_time: float  # seconds between the kept frames
    rest_world: np.ndarray  # J×4×4 float64, all channels zero (the T-pose offsets)
    world: np.ndarray  # F×J×4×4 float32 (ForwardKinematics of each frame)
    roles: dict[str, int]

    @property
    def num_frames(self) -> int:
        return len(self.world)


def load_motion(path: Path, fps: Optional[float] = None) -> Motion:
    """Reads a BVH file (rigless_native.read_bvh), keeping every frame or, with `fps`, every
    round(1 / (frame_time · fps))-th one. Raises ValueError naming the file and the missing
    roles when the skeleton cannot be mapped (RuntimeError/ValueError from the reader for
    unreadable files)."""
    d = native.load().read_bvh(str(path))
    names = list(d["joint_names"])
    parents = np.asarray(d["parents"], np.int32)
    roots = [j for j in range(len(parents)) if parents[j] < 0]
    hips = max(roots, key=lambda r: len(_subtree(parents, r)))
    roles = match_roles(names, parents, hips)
    missing = missing_roles(roles)
    if missing:
        raise ValueError(f"{path}: BVH skeleton lacks roles {missing} (joints: {names})")
    frame_time = float(d["frame_time"])
    step = max(1, round(1.0 / (frame_time * fps))) if fps else 1
    return Motion(Path(path).name, names, parents, frame_time * step,
                  np.asarray(d["rest_world"], np.float64),
                  np.ascontiguousarray(np.asarray(d["world"], np.float32)[::step]), roles)


# Rigs with more of their skin weight than this on joints that the roles do not drive are
# skipped (mrfixit: hands and fingers hang under ArmIK/HandGoal helpers, 26% of the weight).
MAX_UNDRIVEN_WEIGHT = 0.01


def undriven_weight(rig: Rig) -> dict[str, float]:
    """joint name → its share of the total skin weight, for weighted joints outside the hips
    (anchor) subtree or below an IK/control helper joint: retargeting leaves them at rest."""
    share = rig.full_weights.sum(axis=0).astype(np.float64)
    share /= max(share.sum(), 1e-12)
    body = set(_subtree(rig.parents, rig.anchor))
    out = {}
    for j, name in enumerate(rig.joint_names):
        helper = any(_HELPER.search(_lower(rig.joint_names[a])) for a in _ancestors(rig.parents, j))
        if share[j] > 0 and (j not in body or helper):
            out[name] = float(share[j])
    return out


def rig_roles(rig: Rig) -> tuple[Optional[dict[str, int]], str]:
    """(role → joint index, "") for a usable humanoid rig, else (None, reason)."""
    roles = match_roles(rig.joint_names, rig.parents, rig.anchor)
    missing = missing_roles(roles)
    if missing:
        return None, f"roles not found: {', '.join(missing)}"
    undriven = undriven_weight(rig)
    total = sum(undriven.values())
    if total > MAX_UNDRIVEN_WEIGHT:
        worst = sorted(undriven, key=lambda k: -undriven[k])[:3]
        return None, (f"{100 * total:.0f}% of the skin weight on joints the roles do not drive "
                      f"(e.g. {', '.join(worst)}; > {100 * MAX_UNDRIVEN_WEIGHT:.0f}%)")
    return roles, ""


def _segment(positions: np.ndarray, roles: dict[str, int], role: str) -> Optional[np.ndarray]:
    """Unit direction from the role's joint to its first child role at a distinct position."""
    j = roles[role]
    for child in _CHILD_ROLES.get(role, ()):
        if child in roles:
            d = positions[roles[child]] - positions[j]
            length = float(np.linalg.norm(d))
            if length > 1e-6 * max(1.0, float(np.abs(positions).max())):
                return d / length
    return None


def _rig_rest_directions(rig: Rig, roles: dict[str, int]) -> dict[str, np.ndarray]:
    """Rest bone direction per rig role: towards the child role, else bone_directions (main
    child or weighted vertices)."""
    positions = rig.rest_world[:, :3, 3].astype(np.float64)
    fallback = bone_directions(rig)
    out = {}
    for role, j in roles.items():
        d = _segment(positions, roles, role)
        if d is None and np.linalg.norm(fallback[j]) > 0.5:
            d = fallback[j]
        if d is not None:
            out[role] = d
    return out


def _smallest_rotation(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """3×3 rotation taking unit u onto unit v about u × v (π about a perpendicular if
    opposite)."""
    axis = np.cross(u, v)
    s, c = float(np.linalg.norm(axis)), float(np.dot(u, v))
    if s < 1e-9:
        if c > 0:
            return np.eye(3)
        perp = np.cross(u, [1.0, 0.0, 0.0])
        if np.linalg.norm(perp) < 1e-6:
            perp = np.cross(u, [0.0, 1.0, 0.0])
        k = perp / np.linalg.norm(perp)
        return 2.0 * np.outer(k, k) - np.eye(3)
    k = axis / s
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + s * kx + (1 - c) * (kx @ kx)


def rest_alignment(rig: Rig, roles: dict[str, int], motion: Motion) -> dict[str, np.ndarray]:
    """role → A (3×3): the smallest rotation from the rig's rest bone direction onto the BVH's
    (identity for the hips; inherited from the parent role where either direction is missing)."""
    rig_dirs = _rig_rest_directions(rig, roles)
    bvh_pos = motion.rest_world[:, :3, 3]
    out: dict[str, np.ndarray] = {}
    for role in ROLES:  # parents before children
        if role not in roles:
            continue
        v = _segment(bvh_pos, motion.roles, role) if role in motion.roles else None
        if role != "hips" and v is not None and role in rig_dirs:
            out[role] = _smallest_rotation(rig_dirs[role], v)
            continue
        parent = _PARENT_ROLE.get(role)
        while parent is not None and parent not in out:
            parent = _PARENT_ROLE.get(parent)
        out[role] = out[parent] if parent is not None else np.eye(3)
    return out


def _yaw(rotation: np.ndarray) -> float:
    """Heading of a world rotation: the angle about +Y of its image of +Z."""
    forward = rotation @ np.array([0.0, 0.0, 1.0])
    return math.atan2(forward[0], forward[2])


def _rot_y(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def frame_deltas(motion: Motion, world: np.ndarray, keep_heading: bool = False
                 ) -> dict[str, np.ndarray]:
    """role → world rotation delta R_f · R_rest⁻¹ (3×3 float64) of the BVH frame `world`
    (J×4×4, e.g. motion.world[f]); the hips' heading removed unless keep_heading."""
    rot = world[:, :3, :3].astype(np.float64)
    rest = motion.rest_world[:, :3, :3]
    deltas = {role: rot[j] @ rest[j].T for role, j in motion.roles.items()}
    if not keep_heading:
        undo = _rot_y(-_yaw(deltas["hips"]))
        deltas = {role: undo @ d for role, d in deltas.items()}
    return deltas


def retarget_locals(rig: Rig, roles: dict[str, int], motion: Motion, world: np.ndarray,
                    align_rest: bool = True, keep_heading: bool = False,
                    alignment: Optional[dict[str, np.ndarray]] = None) -> np.ndarray:
    """J×4×4 float32 local transforms (rig's posing hierarchy) posing `rig` like the BVH frame
    `world` (J_bvh×4×4). Role joints get W = D · A · W_rest (module docstring; a joint with two
    roles, Minetest's Body as hips and chest, takes the first in ROLES), the others their rest
    local transform; translations stay the rig's rest offsets. `alignment` (rest_alignment of
    this rig and motion) may be passed to skip recomputing it."""
    deltas = frame_deltas(motion, world, keep_heading)
    if align_rest:
        a = alignment if alignment is not None else rest_alignment(rig, roles, motion)
    joint_role: dict[int, str] = {}
    for role in ROLES:
        if role in roles and role in motion.roles:
            joint_role.setdefault(roles[role], role)
    rest_local = rig.rest_local.astype(np.float64)
    rest_world = np.linalg.inv(rig.inverse_bind.astype(np.float64))
    j_count = len(rig.parents)
    linear = np.empty((j_count, 3, 3))
    local = rest_local.copy()
    for j in range(j_count):  # posing order: parents first
        p = rig.parents[j]
        role = joint_role.get(j)
        if role is None:
            linear[j] = rest_local[j, :3, :3] if p < 0 else linear[p] @ rest_local[j, :3, :3]
            continue
        delta = deltas[role] @ a[role] if align_rest else deltas[role]
        linear[j] = delta @ rest_world[j, :3, :3]
        local[j, :3, :3] = linear[j] if p < 0 else np.linalg.inv(linear[p]) @ linear[j]
    return local.astype(np.float32)


def _angle_deg(u: np.ndarray, v: np.ndarray) -> float:
    return math.degrees(math.acos(float(np.clip(np.dot(u, v), -1.0, 1.0))))


def bone_angle_errors(rig: Rig, roles: dict[str, int], motion: Motion, world: np.ndarray,
                      posed_world: np.ndarray, keep_heading: bool = False) -> dict[str, float]:
    """role → angle (degrees) between the posed rig's bone direction (posed_world: J×4×4 rig
    world transforms) and the BVH frame's bone direction, for roles where both are defined
    (BVH heading removed like the deltas)."""
    bvh_pos = world[:, :3, 3].astype(np.float64)
    undo = np.eye(3)
    if not keep_heading:
        hips = motion.roles["hips"]
        undo = _rot_y(-_yaw(world[hips, :3, :3].astype(np.float64) @
                            motion.rest_world[hips, :3, :3].T))
    rig_pos = posed_world[:, :3, 3].astype(np.float64)
    rest_dirs = _rig_rest_directions(rig, roles)
    rest_world = np.linalg.inv(rig.inverse_bind.astype(np.float64))
    out = {}
    for role in roles:
        if role not in motion.roles:
            continue
        v = _segment(bvh_pos, motion.roles, role)
        if v is None:
            continue
        u = _segment(rig_pos, roles, role)
        if u is None and role in rest_dirs:  # leaf bone: rest direction carried by the joint
            j = roles[role]
            m = posed_world[j, :3, :3].astype(np.float64) @ np.linalg.inv(rest_world[j, :3, :3])
            u = m @ rest_dirs[role]
            u = u / max(np.linalg.norm(u), 1e-12)
        if u is not None:
            out[role] = _angle_deg(u, undo @ v)
    return out


def measure_plausibility(rig: Rig, roles: dict[str, int], motion: Motion, frames: list[int],
                         align_rest: bool) -> dict[str, float]:
    """Mean / 90th percentile / max bone-direction angle (degrees) over `frames` and the matched
    roles, and the mean per limb group (arms: shoulder..forearm, legs, trunk)."""
    n = native.load()
    errors: dict[str, list[float]] = {"arms": [], "legs": [], "trunk": []}
    alignment = rest_alignment(rig, roles, motion) if align_rest else None
    for f in frames:
        local = retarget_locals(rig, roles, motion, motion.world[f], align_rest,
                                alignment=alignment)
        posed = n.world_transforms(rig.parents, local)
        for role, e in bone_angle_errors(rig, roles, motion, motion.world[f], posed).items():
            group = ("arms" if any(k in role for k in ARM_ROLES) else
                     "legs" if any(k in role for k in LEG_ROLES) else "trunk")
            errors[group].append(e)
    every = [e for g in errors.values() for e in g]
    out = {"mean": float(np.mean(every)), "p90": float(np.percentile(every, 90)),
           "max": float(np.max(every))}
    out.update({g: float(np.mean(v)) for g, v in errors.items() if v})
    return out


def main() -> None:
    """Prints measure_plausibility (every 25th frame of each BVH, both modes) for one character
    per humanoid skeleton of <shared>/assets: `python -m rigless_train.mocap`."""
    from rigless_train.assets import character_files, load_prepared
    from rigless_train.data import shared_dir

    assets = shared_dir() / "assets"
    motions = [load_motion(p) for p in sorted((assets / "mocap-bvh").glob("*.bvh"))]
    seen = set()
    for path in character_files(assets):
        key = path.relative_to(assets).as_posix()
        prepared, _ = load_prepared(path, key, Path.home() / ".cache" / "rigless", 1500, 15.0, 40)
        if prepared.kind != "humanoid" or prepared.skeleton in seen:
            continue
        seen.add(prepared.skeleton)
        roles, reason = rig_roles(prepared.rig)
        if roles is None:
            print(f"{key}: skipped: {reason}")
            continue
        for align in (False, True):
            cells = []
            for m in motions:
                r = measure_plausibility(prepared.rig, roles, m, list(range(0, m.num_frames, 25)),
                                         align)
                cells.append(f"{m.name} {r['mean']:.1f} (arms {r.get('arms', 0):.1f}, legs "
                             f"{r.get('legs', 0):.1f}, trunk {r.get('trunk', 0):.1f})")
            print(f"{key} {'aligned' if align else 'raw'}: " + "; ".join(cells))


if __name__ == "__main__":
    main()
