"""The slot contact sheet and role-table report: `python3 -m rigless_train.slot_sheet`.

Loads every character of <shared>/assets (the training set), maps its skeleton onto the
canonical slots (rigless_train.slots), writes per character an OBJ of the rest mesh and the
argmax slot per vertex, renders them with rigless-render (front and side views, ten characters
a row) into one PNG, and writes a text report of every skeleton's joint → slot table with the
rules' notes, so a reviewer can check both the picture and the table (docs/parts.md).

    scripts/slot-sheet [--out out/slots] [--image docs/images/slot_sheet.png] [--dev]

--dev also reports, for every character of ../shared/eval/dev, how pure each slot is with
respect to that set's ground-truth parts (the share of the slot's vertices in its most common
part; the dev part sets were made independently, by merging joints per group).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path
from typing import Any, Optional

import numpy as np

from rigless_train import slots
from rigless_train.assets import character_files, load_prepared
from rigless_train.data import DEFAULT_EXCLUDE, REPO, shared_dir


def character_slot_table(prepared) -> tuple[np.ndarray, list[str]]:
    """(J slot ids in the rig's joint order, notes) of a prepared character."""
    rig = prepared.rig
    sk = slots.SkeletonInput(
        names=list(rig.joint_names), parents=np.asarray(rig.parents),
        joint_positions=rig.rest_world[:, :3, 3].astype(np.float64),
        weights=rig.full_weights, vertices=rig.full_rest)  # fmt: skip
    return slots.joint_slots(sk, prepared.skeleton)


def write_obj(path: Path, vertices: np.ndarray, faces: np.ndarray) -> None:
    with open(path, "w", encoding="utf-8") as f:
        for v in vertices:
            f.write(f"v {v[0]:.6g} {v[1]:.6g} {v[2]:.6g}\n")
        for t in faces:
            f.write(f"f {t[0] + 1} {t[1] + 1} {t[2] + 1}\n")


def dev_purity(prepared, labels: np.ndarray, dev: Path) -> Optional[dict[str, Any]]:
    """Purity of each slot w.r.t. the dev set's ground-truth parts of this character, or None
    when dev has no rest mesh for it. Dev meshes merge UV seams, so vertices are matched by
    position (nearest vertex, ~1e-5 of the height apart)."""
    from scipy.spatial import cKDTree

    from rigless_train.bake_cases import dev_stem

    stem = dev_stem(prepared.key)
    obj, parts = dev / "meshes" / f"{stem}.obj", dev / "parts" / f"{stem}.txt"
    if not obj.exists() or not parts.exists():
        return None
    vertices = np.array([line.split()[1:4] for line in open(obj) if line.startswith("v ")], float)
    truth = np.loadtxt(parts, dtype=int)
    _, nearest = cKDTree(prepared.rig.full_rest).query(vertices)
    mine = labels[nearest]
    purity = {}
    for k in sorted(set(mine.tolist())):
        counts = np.bincount(truth[mine == k])
        purity[slots.SLOTS[k].name] = float(counts.max() / counts.sum())
    return purity


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default=str(REPO / "out" / "slots"))
    parser.add_argument("--image", default=str(REPO / "docs" / "images" / "slot_sheet.png"))
    parser.add_argument("--per-row", type=int, default=10)
    parser.add_argument("--size", type=int, default=160)
    parser.add_argument("--cache-dir", default=str(Path.home() / ".cache" / "rigless"))
    parser.add_argument("--dev", action="store_true", help="slot purity against eval/dev parts")
    args = parser.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    assets = shared_dir() / "assets"
    if not assets.is_dir():
        print(f"slot-sheet: {assets} not found (set RIGLESS_SHARED)", file=sys.stderr)
        return 1
    render = REPO / "build" / "release" / "tools" / "rigless-render" / "rigless-render"
    report, tiles, seen = [], [], set()
    for path in character_files(assets):
        key = str(path.relative_to(assets))
        if key in DEFAULT_EXCLUDE:
            continue
        try:
            prepared, _ = load_prepared(path, key, Path(args.cache_dir), 1500, 15.0, 40)
        except (ValueError, RuntimeError) as e:
            print(f"slot-sheet: skipped {key}: {e}", file=sys.stderr)
            continue
        if len(prepared.rig.full_rest) < 50:
            continue
        table, notes = character_slot_table(prepared)
        targets = slots.slot_targets(prepared.rig.full_weights, table)
        labels = targets.argmax(axis=1)
        stem = key.replace("/", "__").rsplit(".", 1)[0]
        write_obj(out / f"{stem}.obj", prepared.rig.full_rest, prepared.faces)
        np.savetxt(out / f"{stem}.parts.txt", labels, fmt="%d")
        tiles.append((out / f"{stem}.obj", Path(key).stem, out / f"{stem}.parts.txt"))
        used = sorted(set(int(x) for x in labels))
        entry = {"file": key, "skeleton": prepared.skeleton,
                 "slots_used": [slots.SLOTS[k].name for k in used],
                 "joints": {n: slots.SLOTS[int(s)].name
                            for n, s in zip(prepared.rig.joint_names, table)},
                 "notes": notes}  # fmt: skip
        if args.dev:
            purity = dev_purity(prepared, labels, shared_dir() / "eval" / "dev")
            if purity is not None:
                entry["dev_purity"] = purity
                low = {k: v for k, v in purity.items() if v < 0.9}
                print(f"   dev purity {key}: min {min(purity.values()):.2f}"
                      + (" (below 0.9: " + ", ".join(f"{k} {v:.2f}" for k, v in low.items()) + ")"
                         if low else ""))
        report.append(entry)
        if prepared.skeleton not in seen:
            seen.add(prepared.skeleton)
            print(f"## {key} (skeleton {prepared.skeleton}): {len(used)} slots")
            for n in notes:
                print(f"   {n}")
            print("   " + ", ".join(f"{n}={s}" for n, s in entry["joints"].items()))
    (out / "slot_tables.json").write_text(json.dumps(report, indent=1))
    rows = []
    for r in range(0, len(tiles), args.per_row):
        png = out / f"row{r // args.per_row}.png"
        cmd = [str(render), "--out", str(png), "--views", "front,side", "--scale", "tile",
               "--size", str(args.size), "--title", f"slots (characters {r + 1}-"
               f"{min(r + args.per_row, len(tiles))} of {len(tiles)})"]
        for obj, label, parts in tiles[r: r + args.per_row]:
            cmd += [f"{obj}:{label}", "--parts", f"{obj}={parts}"]
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
        rows.append(png)
    import matplotlib.image as mpimg

    images = [mpimg.imread(p) for p in rows]
    width = max(im.shape[1] for im in images)
    padded = [np.pad(im, ((0, 0), (0, width - im.shape[1]), (0, 0)), constant_values=1.0)
              for im in images]
    Path(args.image).parent.mkdir(parents=True, exist_ok=True)
    mpimg.imsave(args.image, np.concatenate(padded, axis=0))
    print(f"slot-sheet: {len(tiles)} characters, {len(seen)} skeletons -> {args.image}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
