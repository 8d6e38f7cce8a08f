"""Generates the golden files the C++ parity test compares against (CTest fixture).

    /usr/bin/python3 tests/parity/generate_goldens.py --repo R --out-dir D [--shared-default S]

Models: the committed tiny model (models/tiny), a randomly initialised paper-width model
written here (randomised BatchNorm statistics, so BN folding is exercised) and a tiny one with
the part template and weight smoothing (docs/parts.md: parts the source lacks follow their
ancestors; W diffused over the graph). Cases: a synthetic
mesh triple (always) and a few real triples from <shared>/eval/dev (shared = $RIGLESS_SHARED,
else --shared-default). A missing shared folder fails under CI=true and is skipped otherwise.
Writes D/cases.json: [{"name", "model", "weights", "golden"}, ...].
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

# Real cases: the first case of each of these groups (a ~2.4k-vertex humanoid, ~1k-vertex
# quadrupeds, a changed-proportions pair).
GROUPS = ("same-skeleton/humanoid", "same-skeleton/quadruped", "proportions/humanoid")
PAPER_SEED = 7


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--repo", required=True)
    parser.add_argument("--out-dir", required=True)
    parser.add_argument("--shared-default", default="")
    args = parser.parse_args()
    repo = Path(args.repo)
    sys.path.insert(0, str(repo / "training"))
    from rigless_train import export, golden  # noqa: E402  (needs the path above)
    import dataclasses  # noqa: E402

    from rigless_train import slots  # noqa: E402
    from rigless_train.config import PRESETS  # noqa: E402

    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    models = {"tiny": repo / "models" / "tiny" / "model.safetensors", "paper": out / "paper.safetensors"}
    golden.export_model(PRESETS["paper"], PAPER_SEED, models["paper"], "paper")
    models["template"] = out / "template.safetensors"
    template = dataclasses.replace(
        PRESETS["tiny"], part_parents=tuple(int(p) for p in slots.SLOT_PARENT),
        part_names=tuple(s.name for s in slots.SLOTS), weight_smoothing_steps=2,
        predictor_global_width=8)
    golden.export_model(template, PAPER_SEED, models["template"], "tiny+template")

    triples = {"synthetic": golden.synthetic_meshes(out / "synthetic")}
    shared = Path(os.environ.get("RIGLESS_SHARED") or args.shared_default)
    manifest = shared / "eval" / "dev" / "manifest.jsonl"
    if manifest.is_file():
        cases = [json.loads(line) for line in manifest.read_text().splitlines() if line.strip()]
        for group in GROUPS:
            case = next(c for c in cases if c["group"] == group)
            triples[case["id"].replace("/", "_")] = {
                k: str(manifest.parent / case[k]) for k in ("source_rest", "source_posed", "target_rest")
            }
    elif os.environ.get("CI") == "true":
        print(f"shared eval set missing under CI: {manifest}", file=sys.stderr)
        return 1
    else:
        print(f"note: {manifest} not found; only the synthetic case is generated", file=sys.stderr)

    listing = []
    for model_name, weights in models.items():
        model = export.load_model(weights)
        for case_name, paths in triples.items():
            path = out / f"{model_name}__{case_name}.safetensors"
            golden.write_golden_file(weights, paths["source_rest"], paths["source_posed"],
                                     paths["target_rest"], path, model=model)
            listing.append({"name": f"{model_name}/{case_name}", "model": model_name,
                            "weights": str(weights), "golden": str(path)})
    (out / "cases.json").write_text(json.dumps(listing, indent=1))
    print(f"wrote {len(listing)} golden files to {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
