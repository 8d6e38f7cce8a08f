"""The characters held out of training for honest model selection (training/configs/holdout.json,
docs/parts.md §Honest validation): one list, used by the held-out training runs (excluded),
their validation (included) and the held-out evaluation cases (rigless_train.bake_cases)."""

from __future__ import annotations

import json
from pathlib import Path

HOLDOUT_FILE = Path(__file__).resolve().parents[1] / "configs" / "holdout.json"


def patterns() -> list[str]:
    """Glob patterns on asset keys ("kaykit-adventurers/*")."""
    return list(json.loads(HOLDOUT_FILE.read_text())["patterns"])


def exclusions() -> dict[str, str]:
    """AssetDataset `exclude` entries for every held-out pattern."""
    return {p: "held out of training (training/configs/holdout.json)" for p in patterns()}
