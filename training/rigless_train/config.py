"""Hyper-parameters of the network (ModelConfig).

ModelConfig is stored verbatim (as JSON) in every exported weights file, so a loader can
rebuild the exact architecture from the file alone. Defaults are the paper's widths.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class ModelConfig:
    """Architecture of the pose-transfer network (docs/network.md, docs/weights-format.md)."""

    # K: number of deformation parts (columns of the skinning matrix W).
    num_parts: int = 40
    # Per-vertex input features: position(3) + unit normal(3).
    in_features: int = 6
    # Output widths of the three GCU layers of a trunk; the trunk output is their concat.
    trunk_widths: tuple[int, ...] = (64, 128, 256)
    # Skinning predictor head: MLP[trunk(+global), p0] -> MLP[p0, p1, p2] -> Linear(p2 -> K).
    predictor_widths: tuple[int, int, int] = (256, 256, 128)
    # Width of the predictor's global code: MLP[trunk, g] of the max over the mesh's vertices
    # of the trunk output, concatenated to every vertex's trunk output before the head. The
    # trunk alone sees three rings of neighbours; the global code tells a vertex what body it
    # is on (docs/network.md). 0 = none (the paper's predictor).
    predictor_global_width: int = 0
    # Mesh encoder: local MLP[trunk, local], global MLP[trunk, global], Y = [local, global].
    encoder_local_width: int = 256
    encoder_global_width: int = 256
    # Width of a part code Z (rows of Z are parts).
    part_code_width: int = 128
    # Decoder hidden widths; input 2*part_code_width + 7, output 7 = [t(3), q wxyz(4)].
    decoder_widths: tuple[int, ...] = (256, 128, 128)
    # Predict a residual over the analytic source transform T^s (translation added,
    # quaternion composed) instead of T-hat directly. The last decoder layer is zero-initialised,
    # so the untrained model reproduces the analytic baseline exactly: with a CPU-sized
    # training budget the network only has to learn corrections, and training starts from a
    # sensible output instead of random transforms.
    decoder_residual: bool = True
    # BatchNorm epsilon (all BatchNorm layers) and momentum (training only).
    bn_eps: float = 1e-5
    bn_momentum: float = 0.1
    # Added to the column sums of W before normalising them into H (empty parts).
    part_weight_eps: float = 1e-8
    # Meshes with more faces run on a decimated proxy of about this many faces (serving and
    # training must agree; stored in the weights file).
    proxy_face_budget: int = 5000
    # The part template (docs/parts.md), or empty for a model without one. part_parents[k] is
    # the parent slot of part k (-1 for the root): a part the source has no vertices of takes
    # the motion of its nearest ancestor that it has (a human source moves a bison's tail with
    # its pelvis). part_names[k] names part k in outputs (skinned glTF joints, pictures).
    part_parents: tuple[int, ...] = ()
    part_names: tuple[str, ...] = ()
    # Inference: W is diffused this many times over the rest mesh's graph (each step: the mean
    # of a vertex's row and its neighbours', self-loop included), so that part borders blend
    # instead of tearing. 0 = off. Part of the model: training after the predictor stage and
    # serving must see the same W.
    weight_smoothing_steps: int = 0

    @property
    def trunk_out(self) -> int:
        return sum(self.trunk_widths)

    @property
    def encoder_out(self) -> int:
        return self.encoder_local_width + self.encoder_global_width

    @property
    def decoder_in(self) -> int:
        return 2 * self.part_code_width + 7

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), sort_keys=True)

    @staticmethod
    def from_dict(values: dict[str, Any]) -> ModelConfig:
        known = {f.name: f for f in dataclasses.fields(ModelConfig)}
        unknown = sorted(set(values) - set(known))
        if unknown:
            raise ValueError(f"ModelConfig: unknown field(s) {unknown}; known: {sorted(known)}")
        converted = {k: tuple(v) if isinstance(v, list) else v for k, v in values.items()}
        return ModelConfig(**converted)

    @staticmethod
    def from_json(text: str) -> ModelConfig:
        return ModelConfig.from_dict(json.loads(text))


PAPER = ModelConfig()
# Half widths everywhere (about a quarter of the FLOPs), for CPU training.
SMALL = ModelConfig(
    trunk_widths=(32, 64, 128),
    predictor_widths=(128, 128, 64),
    encoder_local_width=128,
    encoder_global_width=128,
    part_code_width=64,
    decoder_widths=(128, 64, 64),
)
# The committed test model (models/tiny/): small widths, the paper's K.
TINY = ModelConfig(
    trunk_widths=(8, 16, 32),
    predictor_widths=(32, 32, 16),
    encoder_local_width=32,
    encoder_global_width=32,
    part_code_width=16,
    decoder_widths=(32, 16, 16),
)
PRESETS: dict[str, ModelConfig] = {"paper": PAPER, "small": SMALL, "tiny": TINY}


def model_config_from_spec(spec: Any) -> ModelConfig:
    """A ModelConfig from a preset name, or a dict {"preset": name, overrides...}."""
    if isinstance(spec, str):
        if spec not in PRESETS:
            raise ValueError(f"unknown model preset {spec!r}; known: {sorted(PRESETS)}")
        return PRESETS[spec]
    if isinstance(spec, dict):
        spec = dict(spec)
        base = PRESETS[spec.pop("preset", "paper")]
        merged = dataclasses.asdict(base)
        merged.update(spec)
        return ModelConfig.from_dict(merged)
    raise TypeError(f"model config must be a preset name or an object, got {type(spec).__name__}")


def dataclass_from_dict(cls: type, values: dict[str, Any], what: str) -> Any:
    """Builds a (flat) dataclass from a dict, rejecting unknown keys with a clear message."""
    known = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(f"{what}: unknown field(s) {unknown}; known: {sorted(known)}")
    return cls(**values)


__all__ = [
    "ModelConfig",
    "PAPER",
    "SMALL",
    "PRESETS",
    "model_config_from_spec",
    "dataclass_from_dict",
]
