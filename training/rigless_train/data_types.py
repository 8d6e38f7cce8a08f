"""Training samples, batches, and the Dataset protocol every data source implements.

All vertex positions are in the normalised frame of their character's rest mesh
(graph.normalise_rest: bbox centre at the origin, Y extent 1; posed frames use the rest's
centre and scale). A character's rest and posed meshes share vertex order and faces.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Protocol, runtime_checkable

import torch
from torch import Tensor

from rigless_train.graph import GraphBatch, collate_graphs


@dataclass
class Character:
    """One character's rest mesh and static topology (cacheable per character)."""

    name: str
    rest: Tensor  # N×3 float32, normalised
    faces: Tensor  # M×3 int64
    edge_index: Tensor  # 2×E int64 one-ring both directions + self-loops (local indices)
    # N×J ground-truth skinning weights (any J), or None where the asset has no rig.
    gt_skinning: Optional[Tensor] = None
    # S×3 farthest-point samples of the rest mesh for the spread loss, or None (then the
    # spread term skips this character).
    spread_points: Optional[Tensor] = None

    @property
    def num_vertices(self) -> int:
        return int(self.rest.shape[0])


@dataclass
class TrainingSample:
    """A paired sample (the same pose on source and target) plus an unpaired target rest.

    source_posed: N_s×3 frame of `source`; target_posed: N_t×3 ground truth, the same pose
    on `target`; `unpaired`: a third character for the cycle and pseudo-ground-truth terms
    (None disables them for this data source)."""

    source: Character
    source_posed: Tensor
    target: Character
    target_posed: Tensor
    unpaired: Optional[Character] = None


@runtime_checkable
class PoseDataset(Protocol):
    """A data source. `sample` must be a pure function of (index, seed): any randomness
    (pose, augmentation, partner choice) is drawn from `seed`, so that the sampler's state
    alone makes training resumable bit-exactly."""

    def __len__(self) -> int: ...

    def sample(self, index: int, seed: int) -> TrainingSample: ...

    def summary(self) -> dict[str, object]:
        """A JSON-able description stored in exported weights (sources, counts, version)."""
        ...


@dataclass
class CharacterBatch:
    """B characters' rest meshes as one graph, with the per-character extras."""

    graph: GraphBatch
    characters: list[Character]


@dataclass
class TrainingBatch:
    source: CharacterBatch
    source_posed: GraphBatch
    target: CharacterBatch
    target_posed: Tensor  # ΣN_t×3 ground truth, concatenated like target.graph
    unpaired: Optional[CharacterBatch]

    @property
    def size(self) -> int:
        return self.source.graph.num_meshes


def _characters(chars: list[Character], device: torch.device) -> CharacterBatch:
    graph = collate_graphs(
        [c.rest.to(device) for c in chars],
        [c.faces.to(device) for c in chars],
        [c.edge_index.to(device) for c in chars],
    )
    return CharacterBatch(graph, chars)


def collate(samples: list[TrainingSample], device: torch.device | str) -> TrainingBatch:
    """Builds graphs (with normals on every frame) for a list of samples on `device`."""
    device = torch.device(device)
    has_unpaired = [s.unpaired is not None for s in samples]
    if any(has_unpaired) and not all(has_unpaired):
        raise ValueError("a batch must have an unpaired character in every sample or in none")
    source = _characters([s.source for s in samples], device)
    posed = collate_graphs(
        [s.source_posed.to(device) for s in samples],
        [s.source.faces.to(device) for s in samples],
        [s.source.edge_index.to(device) for s in samples],
    )
    target = _characters([s.target for s in samples], device)
    unpaired = _characters([s.unpaired for s in samples], device) if all(has_unpaired) else None
    target_posed = torch.cat([s.target_posed.to(device) for s in samples])
    return TrainingBatch(source, posed, target, target_posed, unpaired)
