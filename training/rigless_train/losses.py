"""The training losses of docs/network.md §Losses and the per-iteration objective.

All vertex terms are in the normalised frame (height 1). "L1" is the mean absolute error over
all coordinates of the batch (so larger meshes weigh more, as every vertex counts once).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from rigless_train import articulation as art
from rigless_train.data_types import TrainingBatch
from rigless_train.graph import collate_graphs, concat_graphs, split_graph, undirected_edges
from rigless_train.model import PoseTransferModel, RestEncoding


@dataclass(frozen=True)
class LossConfig:
    """Loss weights (the authors' where docs/network.md gives them) and loss options."""

    reconstruction: float = 1.0
    # Average the reconstruction L1 with one using ground-truth part translations.
    reconstruction_gt_translation: bool = True
    transformation: float = 1.0
    # Weight of the sign-invariant quaternion L1 inside the transformation term.
    transformation_quaternion: float = 0.5
    cycle: float = 1.0
    pseudo_ground_truth: float = 0.3
    skinning: float = 0.03
    # Vertices with ground-truth max weight above this take part in the skinning term.
    skinning_confidence: float = 0.9
    # Hinge margin (nats) for KL of different-part pairs: loss max(0, margin − KL).
    skinning_margin: float = 1.0
    # Vertex pairs sampled per mesh for the skinning term.
    skinning_pairs: int = 1024
    edge: float = 100.0
    # Our choice (docs/network.md gives no weight): Chamfer in squared normalised units.
    spread: float = 1.0


def l1(a: Tensor, b: Tensor) -> Tensor:
    return (a - b).abs().mean()


def edge_loss(predicted: Tensor, rest: Tensor, edges: Tensor) -> Tensor:
    """Mean over undirected edges of |‖e_pred‖² − ‖e_rest‖²| (edges 2×U, global indices)."""
    e_pred = predicted[edges[0]] - predicted[edges[1]]
    e_rest = rest[edges[0]] - rest[edges[1]]
    return (e_pred.pow(2).sum(1) - e_rest.pow(2).sum(1)).abs().mean()


def quaternion_l1(predicted: Tensor, target: Tensor) -> Tensor:
    """Sign-invariant L1: mean over parts of min(|q̂ − q|₁, |q̂ + q|₁) (q and −q are one rotation)."""
    minus = (predicted - target).abs().sum(-1)
    plus = (predicted + target).abs().sum(-1)
    return torch.minimum(minus, plus).mean()


def transformation_loss(predicted: Tensor, target: Tensor, quaternion_weight: float) -> Tensor:
    """L1 on translations + quaternion_weight × sign-invariant quaternion L1 (B×K×7 each)."""
    trans = (predicted[..., :3] - target[..., :3]).abs().sum(-1).mean()
    return trans + quaternion_weight * quaternion_l1(predicted[..., 3:], target[..., 3:])


def spread_loss(centres: Tensor, points: list[Tensor | None]) -> Tensor:
    """Symmetric Chamfer (squared distances) between each mesh's K part centres (B×K×3) and its
    farthest-point samples; meshes without samples are skipped (0 if none has them)."""
    terms = []
    for b, p in enumerate(points):
        if p is None:
            continue
        d = torch.cdist(centres[b], p.to(centres.device)).pow(2)  # K×S
        terms.append(d.min(dim=1).values.mean() + d.min(dim=0).values.mean())
    if not terms:
        return centres.new_zeros(())
    return torch.stack(terms).mean()


def skinning_contrastive_loss(
    weights: Tensor,
    gt_skinning: list[Tensor | None],
    offsets: list[int],
    confidence: float,
    margin: float,
    pairs: int,
    eps: float = 1e-8,
) -> Tensor:
    """Contrastive skinning term over vertex pairs drawn within predicted parts.

    For each mesh with ground truth: vertices whose GT max weight > confidence are candidates;
    pairs (i, j) are drawn with i uniform over candidates and j uniform over candidates with
    the same predicted part (argmax W). KL(w_i ‖ w_j) is the loss for pairs with the same GT
    part and max(0, margin − KL) for pairs with different GT parts. Uses torch's global RNG.
    """
    terms = []
    for b, (lo, hi) in enumerate(zip(offsets[:-1], offsets[1:])):
        gt = gt_skinning[b]
        if gt is None:
            continue
        gt = gt.to(weights.device)
        w = weights[lo:hi]
        gt_max, gt_part = gt.max(dim=1)
        candidates = torch.nonzero(gt_max > confidence).squeeze(1)
        if candidates.numel() < 2:
            continue
        pred_part = w.detach().argmax(dim=1)[candidates]
        order = torch.argsort(pred_part)
        candidates, pred_part = candidates[order], pred_part[order]
        counts = torch.bincount(pred_part, minlength=w.shape[1])
        starts = torch.cumsum(counts, 0) - counts
        first = torch.randint(candidates.numel(), (pairs,), device=weights.device)
        group = pred_part[first]
        offset = (torch.rand(pairs, device=weights.device) * counts[group]).long()
        second = starts[group] + torch.minimum(offset, counts[group] - 1)
        i, j = candidates[first], candidates[second]
        wi, wj = w[i].clamp_min(eps), w[j].clamp_min(eps)
        kl = (wi * (wi.log() - wj.log())).sum(dim=1)
        same = gt_part[i] == gt_part[j]
        terms.append(torch.where(same, kl, torch.relu(margin - kl)).mean())
    if not terms:
        return weights.new_zeros(())
    return torch.stack(terms).mean()


def _split(enc: RestEncoding, meshes: list[int]) -> list[RestEncoding]:
    """Splits an encoding of concatenated groups of meshes into one encoding per group."""
    out = []
    first = 0
    for graph, count in zip(split_graph(enc.graph, meshes), meshes):
        lo, hi = enc.graph.offsets[first], enc.graph.offsets[first + count]
        out.append(
            RestEncoding(
                graph,
                enc.weights[lo:hi],
                enc.h[lo:hi],
                enc.labels[lo:hi],
                enc.centres[first : first + count],
                enc.codes[first : first + count],
            )
        )
        first += count
    return out


def compute_losses(
    model: PoseTransferModel, batch: TrainingBatch, cfg: LossConfig
) -> dict[str, Tensor]:
    """All weighted loss terms of one iteration plus their sum under "total".

    Every rest mesh of the batch (source, target, unpaired) goes through the predictor and
    encoder in ONE call (rest codes are reused by the cycle's return leg), so an iteration
    costs 3 trunk passes over the batch's meshes instead of one per mesh and leg."""
    groups = [batch.source, batch.target] + ([batch.unpaired] if batch.unpaired else [])
    b = batch.size
    rest = concat_graphs([g.graph for g in groups])
    encodings = _split(model.encode_rest(rest), [b] * len(groups))
    src, tgt = encodings[0], encodings[1]
    out: dict[str, Tensor] = {}

    # Reconstruction and transformation (paired data).
    result = model.transfer(src, batch.source_posed, tgt)
    t_target, _ = art.analytic_transforms(
        tgt.vertices, batch.target_posed, tgt.h, tgt.labels, tgt.graph.batch, tgt.graph.offsets
    )
    rec = l1(result.vertices, batch.target_posed)
    if cfg.reconstruction_gt_translation:
        mixed = torch.cat([t_target[..., :3], result.transforms[..., 3:]], dim=-1)
        rec = 0.5 * (rec + l1(model.apply_transforms(tgt, mixed), batch.target_posed))
    out["reconstruction"] = cfg.reconstruction * rec
    out["transformation"] = cfg.transformation * transformation_loss(
        result.transforms, t_target, cfg.transformation_quaternion
    )
    predicted_meshes = [(result.vertices, tgt)]

    # Cycle source → unpaired → source, and the pseudo ground truth on the unpaired leg.
    if len(encodings) == 3:
        unp = encodings[2]
        forward = model.transfer(src, batch.source_posed, unp)
        pseudo = model.apply_transforms(unp, forward.source_transforms).detach()
        out["pseudo_ground_truth"] = cfg.pseudo_ground_truth * l1(forward.vertices, pseudo)
        posed_unp = collate_graphs(
            [forward.vertices[s] for s in unp.graph.slices()],
            [c.faces.to(forward.vertices.device) for c in batch.unpaired.characters],
            [c.edge_index.to(forward.vertices.device) for c in batch.unpaired.characters],
        )
        back = model.transfer(unp, posed_unp, src)
        out["cycle"] = cfg.cycle * l1(back.vertices, batch.source_posed.positions)
        predicted_meshes += [(forward.vertices, unp), (back.vertices, src)]

    out["edge"] = cfg.edge * torch.stack(
        [edge_loss(v, enc.vertices, undirected_edges(enc.graph.edge_index))
         for v, enc in predicted_meshes]
    ).mean()  # fmt: skip

    chars = [c for g in groups for c in g.characters]
    all_weights = torch.cat([e.weights for e in encodings])
    all_offsets = [0]
    for c in chars:
        all_offsets.append(all_offsets[-1] + c.num_vertices)
    out["skinning"] = cfg.skinning * skinning_contrastive_loss(
        all_weights, [c.gt_skinning for c in chars], all_offsets, cfg.skinning_confidence,
        cfg.skinning_margin, cfg.skinning_pairs,
    )  # fmt: skip
    out["spread"] = cfg.spread * spread_loss(
        torch.cat([e.centres for e in encodings]), [c.spread_points for c in chars]
    )
    out["total"] = torch.stack(list(out.values())).sum()
    return out
