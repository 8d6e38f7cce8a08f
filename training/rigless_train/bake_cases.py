"""Bakes evaluation cases for chosen characters in the manifest format of docs/evaluation.md:
`python3 -m rigless_train.bake_cases --include PATTERN ... --out out/heldout`.

Why: ../shared/eval/dev is built from the training characters, so it measures fit. Model
choices are made on characters held out of training (docs/parts.md §Honest validation); this
writes cases for them with exact ground truth, the way dev's are made:
  same-skeleton/<family>  two characters of one skeleton group in the same clip frame (a clip
                          of the group played by joint name) or the same random pose;
  proportions/<family>    a character (or a copy) and a copy with changed bone lengths
                          (the proportions ranges), in the same pose.
Poses keep the anchor joint at rest (root motion removed); a clip frame is used only if the
source moves by more than 6 % of its height on average (5 % for random poses). Parts files are
the canonical slots of the role tables (rigless_train.slots), one integer per vertex.
Everything is a function of --seed. The output is derived from the assets and keeps their
licences: write it outside the repository's tracked files (out/ is ignored).
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import sys
from pathlib import Path

import numpy as np

from rigless_train import slots
from rigless_train.data import AssetDataset
from rigless_train.poses import PROPORTION_RANGES, anchor_locals, clip_locals, random_locals, skin
from rigless_train.slot_sheet import character_slot_table, write_obj

FAMILY_GROUP = {"humanoid": "humanoid", "animal": "quadruped", "other": "quadruped"}


# Asset folder -> the prefix ../shared/eval/dev gives its meshes ("kaykit__Knight.obj").
DEV_PREFIX = {"gltf-samples": "gltf", "kaykit-adventurers": "kaykit",
              "assimp-rigged-misc": "misc", "kenney-mini-characters": "kenney",
              "minetest-character": "minetest", "ogre-ninja": "ogre", "zeroad-units": "zeroad",
              "quaternius-animals": "quaternius", "quaternius-creatures": "quaternius"}


def dev_stem(key: str) -> str:
    """The mesh file stem eval/dev uses for an asset key: cases baked here use the same names,
    so evaluations that tell characters apart by file stem (nn-parts leaves the query's own
    character out of its library) see one character under one name."""
    folder, file = key.split("/", 1)
    return f"{DEV_PREFIX.get(folder, folder.split('-')[0])}__{Path(file).stem}"


class Baker:
    def __init__(self, dataset: AssetDataset, out: Path, seed: int) -> None:
        self.ds, self.out, self.rng = dataset, out, np.random.default_rng(seed)
        for sub in ("meshes", "posed", "parts"):
            (out / sub).mkdir(parents=True, exist_ok=True)
        self.cases: list[dict] = []
        self.written: set[str] = set()

    def _family(self, i: int) -> str:
        return FAMILY_GROUP[self.ds.entries[i].prepared.kind]

    def _rest(self, i: int, rig, tag: str) -> tuple[str, str]:
        p = self.ds.entries[i].prepared
        name = dev_stem(p.key) + (f"__{tag}" if tag else "")
        mesh, parts = f"meshes/{name}.obj", f"parts/{name}.txt"
        if name not in self.written:
            write_obj(self.out / mesh, rig.full_rest, p.faces)
            table, _ = character_slot_table(p)
            labels = slots.slot_targets(rig.full_weights, table).argmax(1)
            np.savetxt(self.out / parts, labels, fmt="%d")
            self.written.add(name)
        return mesh, parts

    def _locals(self, rig, entry, pose):
        if pose[0] == "clip":
            donor = self.ds.entries[pose[1]].prepared
            return clip_locals(rig, donor.rig, donor.clips[pose[2]].local[pose[3]])
        return random_locals(rig, pose[1], entry.rotated)

    def _displacement(self, rig, posed: np.ndarray) -> float:
        h = float(rig.full_rest[:, 1].max() - rig.full_rest[:, 1].min())
        return float(np.linalg.norm(posed - rig.full_rest, axis=1).mean() / h)

    def _draw_pose(self, s: int, rig, donors: list[int], clip: bool):
        """A pose spec that moves the source enough, or None after 30 tries."""
        entry = self.ds.entries[s]
        for _ in range(30):
            with_clips = [d for d in donors if self.ds.entries[d].prepared.clips]
            if clip and with_clips:
                d = with_clips[int(self.rng.integers(len(with_clips)))]
                clips = self.ds.entries[d].prepared.clips
                c = int(self.rng.integers(len(clips)))
                f = int(self.rng.integers(len(clips[c].times)))
                pose, floor = ("clip", d, c, f), 0.06
            else:
                names = sorted(rig.joint_names)
                rotvecs = dict(zip(names, self.rng.normal(0, 0.3, (len(names), 3))))
                pose, floor = ("random", rotvecs), 0.05
            posed = skin(rig, anchor_locals(rig, self._locals(rig, entry, pose)), full=True)
            if self._displacement(rig, posed) > floor:
                return pose
        return None

    def _pose_name(self, pose) -> str:
        if pose[0] == "clip":
            clip = self.ds.entries[pose[1]].prepared.clips[pose[2]]
            return f"{clip.name}_t{clip.times[pose[3]] - clip.times[0]:.3f}"
        return f"random{int(self.rng.integers(1 << 30))}"

    def add_case(self, group: str, case_id: str, s: int, s_rig, s_tag: str, t: int, t_rig,
                 t_tag: str, pose, meta: dict) -> None:
        posed_name = self._pose_name(pose)
        if any(c["id"] == f"{case_id}/{posed_name}" for c in self.cases):
            return  # the same clip frame drawn twice
        files = {}
        for side, i, rig, tag in (("source", s, s_rig, s_tag), ("target", t, t_rig, t_tag)):
            rest, parts = self._rest(i, rig, tag)
            entry = self.ds.entries[i]
            posed = skin(rig, anchor_locals(rig, self._locals(rig, entry, pose)), full=True)
            name = Path(rest).stem + f"__{posed_name}"
            write_obj(self.out / "posed" / f"{name}.obj", posed, entry.prepared.faces)
            files.update({f"{side}_rest": rest, f"{side}_posed": f"posed/{name}.obj",
                          f"{side}_parts": parts})
            meta[f"{side}_disp"] = round(self._displacement(rig, posed), 4)
        self.cases.append({"id": f"{case_id}/{posed_name}", "group": group, **files,
                           "meta": {"pose": pose[0], **meta}})

    def same_skeleton(self, per_pair: int) -> None:
        for members in self.ds.groups.values():
            if len(members) < 2:
                continue
            for s in members:
                for t in members:
                    if s == t:
                        continue
                    for k in range(per_pair):
                        rig_s = self.ds.entries[s].prepared.rig
                        pose = self._draw_pose(s, rig_s, members, clip=k % 2 == 0)
                        if pose is None:
                            continue
                        ps, pt = self.ds.entries[s].prepared, self.ds.entries[t].prepared
                        group = f"same-skeleton/{self._family(t)}"
                        self.add_case(group, f"heldout/{Path(ps.key).stem}-{Path(pt.key).stem}", s,
                                      ps.rig, "", t, pt.rig, "", pose,
                                      {"source": ps.key, "target": pt.key})

    def proportions(self, per_character: int) -> None:
        for i, entry in enumerate(self.ds.entries):
            if not any(g for g in entry.prepared.joint_groups):
                continue
            kind = "humanoid" if entry.prepared.kind == "humanoid" else "animal"
            copies = []
            for tag in ("v1", "v2"):
                factors = self.ds._factors(self.rng, entry, PROPORTION_RANGES[kind], 0.08)
                copies.append((tag, self.ds._variant(entry, factors, tag)[1], factors))
            p = entry.prepared
            sources = [("", p.rig, None), copies[0]]
            for k in range(per_character):
                s_tag, s_rig, s_f = sources[k % 2]
                t_tag, t_rig, t_f = copies[1] if s_tag == "v1" else copies[0]
                pose = self._draw_pose(i, s_rig, [i], clip=k % 2 == 0)
                if pose is None:
                    continue
                group = f"proportions/{self._family(i)}"
                self.add_case(group, f"heldout-prop/{Path(p.key).stem}/{s_tag or 'orig'}-{t_tag}", i,
                              s_rig, s_tag, i, t_rig, t_tag, pose,
                              {"source_factors": s_f, "target_factors": t_f,
                               "source": p.key, "target": p.key})

    def sequences(self, per_group: int, max_frames: int, fps: float) -> None:
        """Clip cases (the dev-seq format, docs/evaluation.md §Clips): every frame of a clip
        of the group on a source and a target, in `source_frames` / `target_frames` folders
        of frame_NNNN.obj. The clip of each case is the one whose frames move the target fastest."""
        for members in self.ds.groups.values():
            if len(members) < 2:
                continue
            pairs = [(s, t) for s in members for t in members if s != t][:per_group]
            for s, t in pairs:
                ps, pt = self.ds.entries[s].prepared, self.ds.entries[t].prepared
                donors = [d for d in members if self.ds.entries[d].prepared.clips]
                if not donors:
                    continue
                d = donors[0]
                clips = self.ds.entries[d].prepared.clips
                best = max(range(len(clips)), key=lambda c: self._clip_motion(t, d, c))
                clip = clips[best]
                frames = min(len(clip.times), max_frames)
                case = f"heldout-seq/{Path(ps.key).stem}-{Path(pt.key).stem}/{clip.name}"
                folder = self.out / "frames" / case.replace("/", "__")
                files = {}
                for side, i, p in (("source", s, ps), ("target", t, pt)):
                    rest, parts = self._rest(i, p.rig, "")
                    files[f"{side}_parts"] = parts
                    sub = folder / side
                    sub.mkdir(parents=True, exist_ok=True)
                    for f in range(frames):
                        posed = skin(p.rig, anchor_locals(p.rig, self._locals(
                            p.rig, self.ds.entries[i], ("clip", d, best, f))), full=True)
                        write_obj(sub / f"frame_{f:04d}.obj", posed, p.faces)
                    files[f"{side}_rest"] = rest
                    files[f"{side}_frames"] = str((sub).relative_to(self.out))
                self.cases.append({"id": case, "group": f"sequence/{self._family(t)}", **files,
                                   "fps": fps, "frames": frames,
                                   "meta": {"clip": clip.name, "source": ps.key,
                                            "target": pt.key}})

    def _clip_motion(self, t: int, d: int, c: int) -> float:
        """Mean vertex speed (height units per frame) of clip c of donor d played on t: clip
        cases are for temporal stability, so the clip that moves most between frames."""
        rig = self.ds.entries[t].prepared.rig
        clip = self.ds.entries[d].prepared.clips[c]
        if len(clip.times) < 2:
            return 0.0
        h = float(rig.full_rest[:, 1].max() - rig.full_rest[:, 1].min())

        def at(f: int) -> np.ndarray:
            return skin(rig, anchor_locals(rig, self._locals(
                rig, self.ds.entries[t], ("clip", d, c, f))), full=True)

        picks = np.linspace(0, len(clip.times) - 2, 4).astype(int)
        return float(np.mean([np.linalg.norm(at(f + 1) - at(f), axis=1).mean() / h
                              for f in picks]))

    def write(self) -> Path:
        path = self.out / "manifest.jsonl"
        with open(path, "w", encoding="utf-8") as f:
            for c in self.cases:
                f.write(json.dumps(c) + "\n")
        return path


def write_library_without_holdout(path: Path) -> int:
    """A copy of ../shared/eval/dev's manifest without the cases of held-out characters (paths
    made absolute): the nn-parts library for held-out evaluation, which must not contain the
    characters it is evaluated on. Returns the number of cases kept."""
    from rigless_train.data import shared_dir
    from rigless_train.holdout import patterns

    dev = shared_dir() / "eval" / "dev"
    # Held-out rest mesh stems: dev names them <prefix>__<file stem>; a glob on the asset key
    # becomes a glob on the stem.
    held = []
    for pattern in patterns():
        folder, file = pattern.split("/", 1)
        held.append(f"{DEV_PREFIX.get(folder, folder)}__{Path(file).stem if '.' in file else file}")
    kept = []
    for line in open(dev / "manifest.jsonl", encoding="utf-8"):
        case = json.loads(line)
        stems = [Path(case[k]).stem.split("__v")[0] for k in ("source_rest", "target_rest")]
        if any(fnmatch.fnmatch(stem, h) for stem in stems for h in held):
            continue
        for k in list(case):
            if k.endswith(("_rest", "_posed", "_parts")):
                case[k] = str(dev / case[k])
        kept.append(json.dumps(case))
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("\n".join(kept) + "\n")
    return len(kept)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--include", nargs="+", default=[], help="asset key glob patterns")
    parser.add_argument("--library-without-holdout", metavar="MANIFEST",
                        help="only write eval/dev's manifest without the held-out characters")
    parser.add_argument("--holdout", action="store_true",
                        help="the held-out characters of training/configs/holdout.json")
    parser.add_argument("--out")
    parser.add_argument("--seed", type=int, default=2026)
    parser.add_argument("--per-pair", type=int, default=2)
    parser.add_argument("--per-character", type=int, default=4)
    parser.add_argument("--max-pairs-per-group", type=int, default=6)
    parser.add_argument("--sequences", action="store_true",
                        help="write clip cases (every frame, --fps) instead of single frames")
    parser.add_argument("--fps", type=float, default=30.0)
    parser.add_argument("--max-frames", type=int, default=60)
    args = parser.parse_args(argv)
    if args.library_without_holdout:
        n = write_library_without_holdout(Path(args.library_without_holdout))
        print(f"bake_cases: {n} eval/dev cases without held-out characters -> "
              f"{args.library_without_holdout}")
        return 0
    if args.holdout:
        from rigless_train.holdout import patterns

        args.include += patterns()
    if not args.include or not args.out:
        parser.error("give --out DIR and --include PATTERN ... or --holdout")
    fps, frames = (args.fps, args.max_frames) if args.sequences else (15.0, 40)
    ds = AssetDataset(include=args.include, spread_samples=0, unpaired=False, verbose=False,
                      clip_fps=fps, max_clip_frames=frames)
    # Large groups (0 A.D. cattle: 8 characters) would dominate: keep a few members each.
    for g, members in ds.groups.items():
        keep = int(np.ceil(np.sqrt(args.max_pairs_per_group))) + 1
        ds.groups[g] = members[:keep]
    baker = Baker(ds, Path(args.out), args.seed)
    if args.sequences:
        baker.sequences(args.per_pair, args.max_frames, args.fps)
    else:
        baker.same_skeleton(args.per_pair)
        baker.proportions(args.per_character)
    path = baker.write()
    groups: dict[str, int] = {}
    for c in baker.cases:
        groups[c["group"]] = groups.get(c["group"], 0) + 1
    print(f"bake_cases: {len(baker.cases)} cases -> {path}: "
          + ", ".join(f"{g} {n}" for g, n in sorted(groups.items())))
    return 0


if __name__ == "__main__":
    sys.exit(main())
