"""The canonical part template (docs/parts.md): K = 40 slots shared by every species, and the
role tables that map each skeleton of ../shared/assets onto them.

Why: the paper leaves the K parts to emerge from the losses, and with ~80 training characters
they did not (one part covered a bison's head, torso and front legs). Supervising the skinning
predictor with slot targets, the ground-truth skin weights summed per slot, makes part k mean
the same body region on every character: front limbs are arms, hind limbs are legs, and chains
(spine, neck, tail) are split by position along the chain.

Mapping a skeleton (`joint_slots`):
1. Rules on bone names (tokens of the lower-cased name, camelCase split) and hierarchy give
   every joint a kind (head, jaw, ear, neck, tail, limb segment, spine, ...). Limb chains are
   the connected joints of limb kinds; their side (left = +X, the assets face +Z with +Y up)
   is decided from the geometry of the vertices they move, never from the name, and their
   segments by segment words first (upper/lower/hand/...), by position along the chain
   otherwise. Spine joints between the pelvis (where the hind limbs meet) and the chest (where
   the front limbs meet) are split by position; neck and tail chains likewise.
2. SKELETON_OVERRIDES, a reviewed table per skeleton, fixes what the rules get wrong (bones
   only numbered, rigs whose names lie about the body).
3. Joints still without a slot (helpers, props, twist bones) inherit the slot of their nearest
   mapped ancestor; a root without any takes the pelvis.

The contact sheet of scripts/slot-sheet shows the result on every training character.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np


@dataclass(frozen=True)
class Slot:
    name: str
    region: str
    parent: Optional[str]  # the slot an empty slot borrows its motion from


def _limb(side: str, names: Sequence[str], region: str, root: str) -> list[Slot]:
    out, parent = [], root
    for n in names:
        out.append(Slot(f"{n}_{side}", region, parent))
        parent = f"{n}_{side}"
    return out


_FRONT = ("shoulder", "upperarm", "forearm", "hand", "fingers")
_HIND = ("thigh", "shin", "foot", "toes")

SLOTS: tuple[Slot, ...] = tuple(
    [
        Slot("pelvis", "torso", None),
        Slot("spine_lower", "torso", "pelvis"),
        Slot("spine_upper", "torso", "spine_lower"),
        Slot("chest", "torso", "spine_upper"),
        Slot("neck_lower", "neck", "chest"),
        Slot("neck_upper", "neck", "neck_lower"),
        Slot("head", "head", "neck_upper"),
        Slot("jaw", "head", "head"),
        Slot("ear_l", "head", "head"),
        Slot("ear_r", "head", "head"),
        Slot("snout", "head", "head"),
    ]
    + _limb("l", _FRONT, "front limb", "chest")
    + _limb("r", _FRONT, "front limb", "chest")
    + _limb("l", _HIND, "hind limb", "pelvis")
    + _limb("r", _HIND, "hind limb", "pelvis")
    + [
        Slot("tail_1", "tail", "pelvis"),
        Slot("tail_2", "tail", "tail_1"),
        Slot("tail_3", "tail", "tail_2"),
        Slot("tail_4", "tail", "tail_3"),
        Slot("fin_l", "fin or wing", "chest"),
        Slot("fin_r", "fin or wing", "chest"),
        Slot("midleg_front_l", "middle limb", "spine_upper"),
        Slot("midleg_front_r", "middle limb", "spine_upper"),
        Slot("midleg_back_l", "middle limb", "spine_lower"),
        Slot("midleg_back_r", "middle limb", "spine_lower"),
        Slot("hair", "appendage", "head"),
    ]
)
K = len(SLOTS)
SLOT_INDEX = {s.name: k for k, s in enumerate(SLOTS)}
SLOT_PARENT = np.array([SLOT_INDEX[s.parent] if s.parent else -1 for s in SLOTS], np.int64)
assert K == 40, K

# Left/right partner of every slot (itself for centre slots): mirroring swaps them.
MIRROR = np.array(
    [SLOT_INDEX.get(re.sub(r"_([lr])$", lambda m: "_r" if m.group(1) == "l" else "_l", s.name),
                    k) for k, s in enumerate(SLOTS)], np.int64)  # fmt: skip

# -- name rules -------------------------------------------------------------------------------

_STRIP = re.compile(r"^(mixamorig|bip01|b_|bovidae_|elephantidae_|fox_|skeleton_|def_|bone_)+")


def tokens(name: str) -> list[str]:
    """Lower-case word tokens of a bone name: camelCase and digits split, separators dropped,
    'armature' removed (it is not an arm). 'Fox_Fox_BackLeg1_R' -> ['back', 'leg', '1', 'r']."""
    s = re.sub(r"([A-Z]+)([A-Z][a-z])", r"\1 \2", name)
    s = re.sub(r"([a-z])([A-Z])", r"\1 \2", s)
    s = re.sub(r"([A-Za-z])(\d)", r"\1 \2", s)
    s = s.lower().replace("armature", " ")
    words = [w for w in re.split(r"[^a-z0-9]+", s) if w]
    while words and words[0] in ("b", "bovidae", "elephantidae", "fox", "skeleton", "def",
                                  "mixamorig", "bip"):
        words = words[1:]
    return words


def _has(words: list[str], *keys: str) -> bool:
    return any(w in keys for w in words)


def _joined(words: list[str]) -> str:
    return "".join(words)


def _contains(joined: str, keys: Sequence[str]) -> bool:
    """Whether a limb word of 3+ letters is inside a run-together name ("upperleg")."""
    return any(len(k) >= 3 and k in joined for k in keys)


# Non-deforming or carried bones: they never define a slot and inherit their parent's.
_HELPER = ("ik", "pole", "target", "control", "goal", "null", "slot", "weapon", "shield",
           "sheath", "quiver", "ammo", "projectile", "bow", "handslot", "roll", "orientation",
           "twist")
_HIND_WORDS = ("leg", "legs", "thigh", "shin", "calf", "knee", "foot", "toe", "femur", "hind",
               "rear", "reart", "ankle", "upleg", "heel")
_FRONT_WORDS = ("arm", "forearm", "lowerarm", "upperarm", "hand", "wrist", "finger", "thumb",
                "clavicle", "elbow", "fore", "front", "palm", "shouder")


def joint_kind(name: str) -> Optional[str]:
    """The kind the name rules give a bone, or None (spine/torso/unknown: decided by the
    hierarchy). Kinds: helper, head, jaw, ear, snout, hair, neck, tail, fin, front, hind,
    midfront, midback, spine, pelvis."""
    w = tokens(name)
    j = _joined(w)
    if not w:
        return None
    if _has(w, *_HELPER) or j.startswith("ik") or "handslot" in j:
        return "helper"
    if _has(w, "hoof", "toe", "toes", "finger", "fingertip", "thumb", "claw"):
        return "extremity"  # the limb it ends: its parent's limb kind
    if _has(w, "eye", "eyelid", "brow", "eyebrow", "cheek", "lip", "helmet", "skull"):
        return "head"
    if _has(w, "jaw", "mouth", "tongue", "chin", "maxila", "maxilla", "mandible"):
        return "jaw"
    if _has(w, "ear", "eartip", "horn", "antler"):
        return "ear"
    if _has(w, "trunk", "snout", "beak", "nose"):
        return "snout"
    if _has(w, "hair", "ptail", "ponytail", "pony", "mane", "cape", "braid"):
        return "hair"
    if _has(w, "head"):
        return "head"
    if _has(w, "neck", "cervical"):
        return "neck"
    if _has(w, "tail"):
        return "tail"
    if _has(w, "fin", "wing", "flipper"):
        return "fin"
    if _has(w, "spine", "vertebrae", "lumbar", "dorsal"):
        return "spine"  # before "front": Testwuson's Spine_Front01..05 are its spine
    if _has(w, "mid") and (_has(w, *_HIND_WORDS) or _has(w, *_FRONT_WORDS)):
        return "midfront" if _has(w, "front", "fore", "top") else "midback"
    if _has(w, "back", "rear", "reart", "hind") and _has(w, *_HIND_WORDS, "shoulder", "hip"):
        return "hind"
    if _has(w, "shoulder") and _has(w, *_SIDE_WORDS):
        return "front"  # a sided shoulder (0 A.D. "shoulder_L") starts an arm
    if _has(w, "front", "fore") or j.startswith("fore") or "forearm" in j:
        return "front"
    if _has(w, *_FRONT_WORDS) or _contains(j, _FRONT_WORDS):
        return "front"
    if _has(w, *_HIND_WORDS) or _contains(j, _HIND_WORDS):
        return "hind"
    if _has(w, "hip") and _has(w, *_SIDE_WORDS):
        return "hind"  # a sided hip (BCN "B_Hip_Left", mrfixit "Hip.L") starts a leg
    if _has(w, "pelvis", "hips", "hip"):
        return "pelvis"
    if _has(w, "spine", "back", "torso", "chest", "body", "abdomen", "thorax", "belly",
            "vertebrae", "dorsal", "lumbar", "shoulders", "ribs", "waist"):
        return "spine"
    return None


# Limb levels from the body outward: 0 girdle, 1 upper, 2 lower, 3 hand/foot, 4 digits. Words
# are tried from the outer end inward (first match wins), so "UpperFoot" is a foot.
_LEVEL_WORDS = (
    (4, ("finger", "thumb", "fingertip", "digit", "claw", "hoof", "toe", "toes", "phalanx")),
    (3, ("hand", "wrist", "palm", "paw", "foot", "ankle", "heel", "bottom")),
    (2, ("forearm", "lowerarm", "lower", "low", "elbow", "calf", "shin", "knee", "mid")),
    (1, ("upperarm", "upper", "up", "thigh", "top", "humerus", "femur", "upleg")),
    (0, ("shoulder", "shouder", "clavicle", "scapula", "collar", "hip")),
)
# Slot of each level: hind limbs have no girdle slot (a hip bone moves with the thigh).
_LEVEL_SLOTS = {"front": _FRONT, "hind": ("thigh",) + _HIND}
_SIDE_WORDS = ("l", "r", "left", "right")


def _level_word(words: list[str]) -> Optional[int]:
    j = _joined(words)
    for level, keys in _LEVEL_WORDS:
        if _has(words, *keys) or any(k in j for k in keys if len(k) > 4):
            return level
    return None


# -- per-skeleton overrides (reviewed on the contact sheet) ----------------------------------
# Keyed by skeleton hash (assets.skeleton_hash: the assets README's `skeleton` column) with the
# files' names for the reader; values map joint names to slot names (or "inherit").
SKELETON_OVERRIDES: dict[str, dict[str, str]] = {
    # ogre-ninja/ninja.glb: bones only numbered. Read from the rest pose (heights in units of
    # the body height): 2 hips (0.57), 3-6 spine to the shoulders (0.62-0.85), 7-8 neck/head,
    # 9-13 the arm on -X (the right), 14-17 on +X, 18-22 and 23-27 the legs.
    "8abc8cd2": {"Joint1": "pelvis", "Joint2": "pelvis", "Joint3": "spine_lower",
                 "Joint4": "spine_lower", "Joint5": "spine_upper", "Joint6": "chest",
                 "Joint7": "neck_lower", "Joint8": "head", "Joint9": "shoulder_r",
                 "Joint10": "upperarm_r", "Joint11": "forearm_r", "Joint12": "hand_r",
                 "Joint13": "fingers_r", "Joint14": "shoulder_l", "Joint15": "upperarm_l",
                 "Joint16": "forearm_l", "Joint17": "hand_l", "Joint18": "thigh_r",
                 "Joint19": "shin_r", "Joint20": "foot_r", "Joint21": "toes_r",
                 "Joint23": "thigh_l", "Joint24": "shin_l", "Joint25": "foot_l",
                 "Joint26": "toes_l"},
    # Quaternius fish (Blobfish, Koi, Shark, Swordfish): one chain Main1 (head) .. Main6 (tail).
    "6605bb1f": {"Main1": "head", "Main2": "chest", "Main3": "spine_upper",
                 "Main4": "spine_lower", "Main5": "tail_1", "Main6": "tail_2"},
    # Quaternius snakes: Root/Body/Chest/Neck/Head chain, the tail and the mouth under Root.
    "15427f9a": {"Root": "pelvis", "Body": "spine_lower", "Chest": "spine_upper",
                 "Neck": "neck_lower", "Head": "head", "Mouth": "head"},
    # Quaternius rat: all legs hang from Body (the belly); Back is the tail root, Hips the rear
    # body, Torso the middle, Shoulders the front.
    "6966fc08": {"Body": "spine_lower", "Back": "pelvis", "Hips": "pelvis",
                 "Torso": "spine_upper", "Shoulders": "chest"},
    # Quaternius frog: likewise (Body unweighted).
    "a7f74ae3": {"Back": "pelvis", "Hips": "spine_lower", "Torso": "spine_upper",
                 "Shoulders": "chest"},
    # 0 A.D. wolf: a flat hierarchy (every chain is a root). Bone carries the tail (pelvis),
    # Bone_005 the loins, Bone_012 the belly, Bone_001 the neck and front legs.
    "535ec923": {"Bone": "pelvis", "Bone_005": "spine_lower", "Bone_012": "spine_upper",
                 "Bone_001": "chest"},
}


# Kind rules per skeleton, tried before the name rules: (regex on the joint name, kind).
SKELETON_KINDS: dict[str, tuple[tuple[str, str], ...]] = {
    # 0 A.D. giraffes: "_f_" / "_r_" mean front / rear (not right), "pelvis_upper" the girdle.
    "d2cedc1b": ((r"_f_", "front"), (r"_r_", "hind")),
}


# -- the mapping -----------------------------------------------------------------------------


def _children(parents: np.ndarray) -> list[list[int]]:
    out: list[list[int]] = [[] for _ in parents]
    for j, p in enumerate(parents):
        if p >= 0:
            out[p].append(j)
    return out


def _ancestors(parents: np.ndarray, j: int) -> list[int]:
    out = []
    while parents[j] >= 0:
        j = int(parents[j])
        out.append(j)
    return out


def _lca(parents: np.ndarray, joints: list[int]) -> Optional[int]:
    if not joints:
        return None
    common = None
    for j in joints:
        chain = [j] + _ancestors(parents, j)
        common = chain if common is None else [a for a in common if a in set(chain)]
    return common[0] if common else None


def _path(parents: np.ndarray, a: int, b: int) -> list[int]:
    """Joints on the tree path from a to b, both included."""
    up_a = [a] + _ancestors(parents, a)
    up_b = [b] + _ancestors(parents, b)
    common = next(x for x in up_a if x in set(up_b))
    return up_a[: up_a.index(common) + 1] + list(reversed(up_b[: up_b.index(common)]))


def _split(joints: list[int], names: Sequence[str]) -> dict[int, str]:
    """Evenly assigns an ordered chain of joints to an ordered list of slot names."""
    out = {}
    n = len(joints)
    for i, j in enumerate(joints):
        out[j] = names[min(len(names) - 1, (i * len(names)) // max(n, 1))]
    return out


@dataclass
class SkeletonInput:
    names: list[str]
    parents: np.ndarray  # J, posing hierarchy (parents may come after children)
    joint_positions: np.ndarray  # J×3 rest world positions
    weights: np.ndarray  # N×J skin weights of the full rest mesh
    vertices: np.ndarray  # N×3 full rest mesh


def joint_slots(sk: SkeletonInput, skeleton: str = "") -> tuple[np.ndarray, list[str]]:
    """(J slot ids, notes) for a skeleton: see the module docstring. Notes list the decisions a
    reviewer should see (chains found, sides, fallbacks)."""
    names, parents = sk.names, np.asarray(sk.parents)
    jn = len(names)
    notes: list[str] = []
    mass = sk.weights.sum(axis=0)
    weighted = mass > 1e-6
    centroid = np.where(
        weighted[:, None],
        (sk.weights.T @ sk.vertices.astype(np.float64)) / np.maximum(mass, 1e-12)[:, None],
        sk.joint_positions,
    )
    children = _children(parents)
    kind_rules = SKELETON_KINDS.get(skeleton, ())
    kinds = []
    for n in names:
        rule = next((k for pattern, k in kind_rules if re.search(pattern, n)), None)
        kinds.append(rule if rule is not None else joint_kind(n))
    slot: dict[int, str] = {}
    overrides = SKELETON_OVERRIDES.get(skeleton, {})

    # Weighted "helpers" are real bones (Quaternius IK feet): classify them by their other
    # words, without the helper words.
    for j in range(jn):
        if kinds[j] == "helper" and weighted[j]:
            w = [t for t in tokens(names[j]) if t not in _HELPER]
            kinds[j] = joint_kind(" ".join(w)) if w else None
            if kinds[j] is None and parents[j] >= 0:
                kinds[j] = kinds[parents[j]] if kinds[parents[j]] in ("front", "hind") else None

    # Limb chains: connected joints of one limb kind (a chain keeps its parent's limb kind
    # for descendants without a kind of their own, e.g. numbered toes).
    limb_kinds = ("front", "hind", "midfront", "midback")
    for j in _topological(parents):
        p = parents[j]
        if kinds[j] in (None, "extremity") and p >= 0 and kinds[p] in limb_kinds:
            kinds[j] = kinds[p]
    chains: list[list[int]] = []
    in_chain = [-1] * jn
    for j in _topological(parents):
        if kinds[j] not in limb_kinds:
            continue
        p = parents[j]
        if p >= 0 and in_chain[p] >= 0 and kinds[p] == kinds[j]:
            in_chain[j] = in_chain[p]
            chains[in_chain[j]].append(j)
        else:
            in_chain[j] = len(chains)
            chains.append([j])

    limb_roots = {"front": [], "hind": []}
    for c in chains:
        kind = kinds[c[0]]
        m = sum(mass[j] for j in c)
        if m <= 1e-6:
            continue  # pole targets and other unweighted helpers: they inherit below
        if m > 1e-6:
            x = sum(mass[j] * centroid[j, 0] for j in c) / m
        else:
            x = float(np.mean([sk.joint_positions[j, 0] for j in c]))
        side = "l" if x > 0 else "r"
        if kind in ("midfront", "midback"):
            for j in c:
                slot[j] = f"midleg_{'front' if kind == 'midfront' else 'back'}_{side}"
            notes.append(f"{kind} chain {names[c[0]]} ({len(c)} joints): side {side}")
            continue
        # Level per joint: a level word, else one step further out than the parent's (a
        # weighted joint) so a chain of unnamed segments walks upper -> lower -> hand -> digits;
        # never back towards the body.
        segments = _LEVEL_SLOTS[kind]
        level: dict[int, int] = {}
        for j in c:
            word = _level_word(tokens(names[j]))
            p = int(parents[j])
            if p in level:
                step = level[p] + 1 if weighted[j] else level[p]
                lv = max(word, level[p]) if word is not None else step
            else:
                lv = word if word is not None else 1
            level[j] = min(lv, 4)
            slot[j] = f"{segments[level[j]]}_{side}"
        if kind in ("front", "hind") and min(level.values()) <= 1:
            limb_roots[kind].append(c[0])  # a limb from its girdle or upper segment
        notes.append(f"{kind} chain {names[c[0]]}: side {side} (x {x:+.3f}), "
                     + ", ".join(f"{names[j]}={slot[j]}" for j in c))

    # Pelvis and chest: where the hind and the front limbs meet (the anchor otherwise).
    anchor = _anchor(parents, mass)
    pelvis = _lca(parents, limb_roots["hind"]) if limb_roots["hind"] else None
    chest = _lca(parents, limb_roots["front"]) if limb_roots["front"] else None
    if pelvis is not None and pelvis in limb_roots["hind"]:
        pelvis = int(parents[pelvis]) if parents[pelvis] >= 0 else pelvis
    if chest is not None and chest in limb_roots["front"]:
        chest = int(parents[chest]) if parents[chest] >= 0 else chest
    if pelvis is None:
        pelvis = anchor
    for j in (pelvis, chest):
        if j is not None and j in slot:
            slot.pop(j)  # a limb joint cannot be the torso
    slot.setdefault(pelvis, "pelvis")
    notes.append(f"pelvis {names[pelvis]}, chest {names[chest] if chest is not None else '-'}")

    # Head chain: the head joint (by name), its neck (named neck joints or the unnamed joints
    # between chest and head).
    heads = [j for j in range(jn) if kinds[j] == "head" and not any(
        kinds[a] == "head" for a in _ancestors(parents, j))]
    head = max(heads, key=lambda j: mass[j] + sum(mass[d] for d in _descendants(children, j)),
               default=None)
    if head is None:
        # No head bone (CesiumMan): the head is skinned to the end of the neck chain.
        necks = [j for j in range(jn) if kinds[j] == "neck" and weighted[j]
                 and not any(kinds[c] == "neck" for c in children[j])]
        head = max(necks, key=lambda j: len(_ancestors(parents, j)), default=None)
    if head is not None:
        slot[head] = "head"
        torso_top = chest if chest is not None else pelvis
        path = _path(parents, torso_top, head)[1:-1]
        neck = [j for j in path if kinds[j] == "neck"]
        rest = [j for j in path if kinds[j] != "neck"]
        slot.update(_split(neck, ("neck_lower", "neck_upper")) if len(neck) > 1
                    else {j: "neck_lower" for j in neck})
        for j in rest:
            slot.setdefault(j, "chest")
    if chest is not None:
        slot[chest] = "chest"
        spine = _path(parents, pelvis, chest)[1:-1]
        spine = [j for j in spine if j not in slot]
        if len(spine) == 1:
            slot[spine[0]] = "spine_lower"
        elif len(spine) > 1:
            slot.update(_split(spine, ("spine_lower", "spine_upper")))

    # Named kinds not handled above.
    for j in _topological(parents):
        if j in slot:
            continue
        k = kinds[j]
        if k in ("jaw", "snout", "hair"):
            slot[j] = k
        elif k in ("ear", "fin"):
            # One side per chain of ear (fin) joints, from the vertices the chain moves.
            top = j
            while parents[top] >= 0 and kinds[parents[top]] == k:
                top = int(parents[top])
            chain = [top] + [d for d in _descendants(children, top) if kinds[d] == k]
            m = sum(mass[c] for c in chain)
            x = (sum(mass[c] * centroid[c, 0] for c in chain) / m if m > 1e-6
                 else float(sk.joint_positions[top, 0]))
            for c in chain:
                slot[c] = f"{k}_{'l' if x > 0 else 'r'}"
        elif k == "neck":
            slot[j] = "neck_lower"
        elif k == "head":
            slot[j] = "head"
    # Tail chains: from their first tail joint outward, split in four.
    for j in range(jn):
        if kinds[j] == "tail" and (parents[j] < 0 or kinds[parents[j]] != "tail"):
            chain = [j]
            while True:
                nxt = [c for c in children[chain[-1]] if kinds[c] == "tail"]
                if not nxt:
                    break
                chain.append(max(nxt, key=lambda c: len(_descendants(children, c))))
            # A "tail" hanging from the neck or head is hair (BCN's ponytail B_PTail1..3).
            if any(kinds[a] in ("head", "neck") for a in _ancestors(parents, j)):
                for t in chain:
                    slot[t] = "hair"
            else:
                slot.update(_split(chain, ("tail_1", "tail_2", "tail_3", "tail_4")))
    # Remaining torso joints: spine words above the pelvis → spine_lower, else inherit.
    for j in range(jn):
        if j not in slot and kinds[j] == "spine" and weighted[j]:
            up = _ancestors(parents, j)
            if chest is not None and chest in up:
                slot[j] = "chest"
            elif pelvis in up or j in _ancestors(parents, pelvis):
                slot[j] = "spine_lower" if pelvis in up else "pelvis"

    for name, s in overrides.items():
        if name in names:
            j = names.index(name)
            if s == "inherit":
                slot.pop(j, None)
            else:
                slot[j] = s
    # Inheritance: unmapped joints take their nearest mapped ancestor's slot.
    out = np.full(jn, -1, np.int64)
    for j in _topological(parents):
        if j in slot:
            out[j] = SLOT_INDEX[slot[j]]
        elif parents[j] >= 0 and out[parents[j]] >= 0:
            out[j] = out[parents[j]]
        else:
            out[j] = SLOT_INDEX["pelvis"]
    return out, notes


def _topological(parents: np.ndarray) -> list[int]:
    order, placed = [], set()
    while len(order) < len(parents):
        progressed = False
        for j in range(len(parents)):
            if j not in placed and (parents[j] < 0 or parents[j] in placed):
                order.append(j)
                placed.add(j)
                progressed = True
        if not progressed:
            raise ValueError("joint hierarchy has a cycle")
    return order


def _descendants(children: list[list[int]], j: int) -> list[int]:
    out, stack = [], list(children[j])
    while stack:
        c = stack.pop()
        out.append(c)
        stack.extend(children[c])
    return out


def _anchor(parents: np.ndarray, mass: np.ndarray) -> int:
    """From the most weighted root down, the first joint that is weighted or branches."""
    children = _children(parents)
    subtree = mass.astype(np.float64).copy()
    for j in reversed(_topological(parents)):
        if parents[j] >= 0:
            subtree[parents[j]] += subtree[j]
    roots = [j for j in range(len(parents)) if parents[j] < 0]
    j = max(roots, key=lambda r: subtree[r])
    while mass[j] <= 1e-6:
        heavy = [c for c in children[j] if subtree[c] > 0]
        if len(heavy) != 1:
            break
        j = heavy[0]
    return j


def slot_targets(weights: np.ndarray, joint_slot: np.ndarray) -> np.ndarray:
    """N×K per-vertex slot targets: the skin weights summed per slot (rows sum to 1 where the
    weights do)."""
    onehot = np.zeros((len(joint_slot), K), np.float32)
    onehot[np.arange(len(joint_slot)), joint_slot] = 1.0
    return weights.astype(np.float32) @ onehot
