"""The pose-transfer network of docs/network.md (forward order: docs/weights-format.md).

Module attribute names are chosen so that `state_dict()` keys equal the tensor names of
tensor_names.py (BatchNorm's num_batches_tracked excepted); a test keeps them in sync.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn

from rigless_train import articulation as art
from rigless_train.config import ModelConfig
from rigless_train.graph import GraphBatch


class MLP(nn.Module):
    """MLP[a, b, c, ...]: per layer Linear → ReLU → BatchNorm1d (BN after the ReLU).

    Submodules lin{l} and bn{l}, l = 0 .. len(widths) - 2."""

    def __init__(self, widths: tuple[int, ...] | list[int], cfg: ModelConfig) -> None:
        super().__init__()
        self.num_layers = len(widths) - 1
        for layer, (a, b) in enumerate(zip(widths[:-1], widths[1:])):
            self.add_module(f"lin{layer}", nn.Linear(a, b))
            self.add_module(f"bn{layer}", nn.BatchNorm1d(b, eps=cfg.bn_eps, momentum=cfg.bn_momentum))

    def forward(self, x: Tensor) -> Tensor:
        for layer in range(self.num_layers):
            x = getattr(self, f"bn{layer}")(torch.relu(getattr(self, f"lin{layer}")(x)))
        return x


def max_over_incoming_reference(messages: Tensor, receivers: Tensor, num_vertices: int) -> Tensor:
    """REFERENCE: out[i] = max over edges e with receivers[e] = i of messages[e] (E×C → N×C).

    torch 1.13's scatter_reduce('amax') backward is ~10× slower than the forward and counts
    the (excluded) initial value as a tie, so it is used only as the reference for values."""
    out = torch.zeros(num_vertices, messages.shape[1], dtype=messages.dtype, device=messages.device)
    index = receivers[:, None].expand(-1, messages.shape[1])
    return out.scatter_reduce(0, index, messages, reduce="amax", include_self=False)


class _SegmentMax(torch.autograd.Function):
    """Max over contiguous segments of rows; the gradient is shared equally by tied maxima
    (ties are common: ReLU zeros map to one BatchNorm value). torch 1.13's own segment_reduce
    backward gets ties wrong, hence the explicit backward."""

    @staticmethod
    def forward(ctx, messages: Tensor, receivers: Tensor, lengths: Tensor) -> Tensor:  # type: ignore[override]
        out = torch.segment_reduce(messages, "max", lengths=lengths, axis=0)
        winners = messages == out.index_select(0, receivers)
        ties = torch.segment_reduce(winners.to(messages.dtype), "sum", lengths=lengths, axis=0)
        ctx.save_for_backward(winners, ties, receivers)
        return out

    @staticmethod
    def backward(ctx, grad: Tensor) -> tuple[Tensor, None, None]:  # type: ignore[override]
        winners, ties, receivers = ctx.saved_tensors
        return (grad / ties).index_select(0, receivers) * winners, None, None


def max_over_incoming(messages: Tensor, receivers: Tensor, in_degree: Tensor) -> Tensor:
    """out[i] = max over the incoming edges of i (E×C → N×C); edges sorted by receiver,
    in_degree[i] >= 1 their count per vertex (GraphBatch guarantees both)."""
    return _SegmentMax.apply(messages, receivers, in_degree)


class EdgeConv(nn.Module):
    """EdgeConv(C_in → C_out): message j→i = MLP[2C_in, C_out, C_out]([x_i, x_j − x_i]),
    max-aggregated over the incoming edges of i (self-loop included).

    The first Linear W = [A | B] (columns 0..C_in−1 act on x_i, the rest on x_j − x_i) is
    evaluated split: W[x_i, x_j − x_i] + b = ((A − B) x_i + b) + B x_j, two per-vertex GEMMs
    gathered per edge; the second Linear is one per-edge GEMM. Parameters keep the unsplit
    layout (lin0.weight is C_out×2C_in), identical to forward_reference."""

    def __init__(self, c_in: int, c_out: int, cfg: ModelConfig) -> None:
        super().__init__()
        self.c_in = c_in
        self.lin0 = nn.Linear(2 * c_in, c_out)
        self.bn0 = nn.BatchNorm1d(c_out, eps=cfg.bn_eps, momentum=cfg.bn_momentum)
        self.lin1 = nn.Linear(c_out, c_out)
        self.bn1 = nn.BatchNorm1d(c_out, eps=cfg.bn_eps, momentum=cfg.bn_momentum)

    def forward(self, x: Tensor, edge_index: Tensor, in_degree: Tensor) -> Tensor:
        senders, receivers = edge_index[0], edge_index[1]
        a = self.lin0.weight[:, : self.c_in]
        b = self.lin0.weight[:, self.c_in :]
        per_receiver = torch.addmm(self.lin0.bias, x, (a - b).t())
        per_sender = x @ b.t()
        # In-place ops on fresh E×C temporaries: the per-edge tensors dominate memory traffic.
        h = per_receiver.index_select(0, receivers).add_(per_sender.index_select(0, senders))
        h = self.bn0(h.relu_())
        h = self.bn1(self.lin1(h).relu_())
        return max_over_incoming(h, receivers, in_degree)

    def forward_reference(self, x: Tensor, edge_index: Tensor) -> Tensor:
        """REFERENCE: the message MLP literally on [x_i, x_j − x_i] per edge."""
        senders, receivers = edge_index[0], edge_index[1]
        xi, xj = x[receivers], x[senders]
        h = self.bn0(torch.relu(self.lin0(torch.cat([xi, xj - xi], dim=1))))
        h = self.bn1(torch.relu(self.lin1(h)))
        return max_over_incoming_reference(h, receivers, x.shape[0])


class GCU(nn.Module):
    """GCU(C_in → C_out) = EdgeConv(C_in → C_out) then MLP[C_out, C_out]."""

    def __init__(self, c_in: int, c_out: int, cfg: ModelConfig) -> None:
        super().__init__()
        self.edge = EdgeConv(c_in, c_out, cfg)
        self.mlp = MLP((c_out, c_out), cfg)

    def forward(self, x: Tensor, edge_index: Tensor, in_degree: Tensor) -> Tensor:
        return self.mlp(self.edge(x, edge_index, in_degree))


class Trunk(nn.Module):
    """GCU(6→w0) → GCU(w0→w1) → GCU(w1→w2); output [h0, h1, h2] (ΣN × Σw)."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.num_layers = len(cfg.trunk_widths)
        widths = (cfg.in_features,) + tuple(cfg.trunk_widths)
        for g in range(self.num_layers):
            self.add_module(f"gcu{g}", GCU(widths[g], widths[g + 1], cfg))

    def forward(self, graph: GraphBatch) -> Tensor:
        x, outs = graph.x, []
        for g in range(self.num_layers):
            x = getattr(self, f"gcu{g}")(x, graph.edge_index, graph.in_degree)
            outs.append(x)
        return torch.cat(outs, dim=1)


class SkinningPredictor(nn.Module):
    """g_s: trunk → MLP[448, p0] → MLP[p0, p1, p2] → Linear(p2 → K) → row softmax = W."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        p0, p1, p2 = cfg.predictor_widths
        self.trunk = Trunk(cfg)
        self.global_width = cfg.predictor_global_width
        if self.global_width > 0:
            self.global_mlp = MLP((cfg.trunk_out, self.global_width), cfg)
        self.mlp0 = MLP((cfg.trunk_out + self.global_width, p0), cfg)
        self.mlp1 = MLP((p0, p1, p2), cfg)
        self.out = nn.Linear(p2, cfg.num_parts)
        self.smoothing_steps = cfg.weight_smoothing_steps

    def logits(self, graph: GraphBatch) -> Tensor:
        features = self.trunk(graph)
        if self.global_width > 0:
            glob = self.global_mlp(max_per_mesh(features, graph.offsets))
            features = torch.cat([features, glob[graph.batch]], dim=1)
        return self.out(self.mlp1(self.mlp0(features)))

    def forward(self, graph: GraphBatch) -> Tensor:
        """ΣN×K skinning weights, rows on the simplex (diffused over the graph when the model
        says so: ModelConfig.weight_smoothing_steps)."""
        w = torch.softmax(self.logits(graph), dim=1)
        return art.diffuse_weights(w, graph.edge_index, graph.in_degree,
                                   self.smoothing_steps)


def max_per_mesh(values: Tensor, offsets: list[int]) -> Tensor:
    """B×C: max over the vertices of each mesh."""
    return torch.stack([values[a:b].max(dim=0).values for a, b in zip(offsets[:-1], offsets[1:])])


class MeshEncoder(nn.Module):
    """g_e: per-vertex Y = [local MLP(trunk), broadcast MLP(max over vertices of trunk)],
    pooled into parts with H: Z = BN(ReLU(Linear(Hᵀ Y))), B×K×code."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.trunk = Trunk(cfg)
        self.local_mlp = MLP((cfg.trunk_out, cfg.encoder_local_width), cfg)
        self.global_mlp = MLP((cfg.trunk_out, cfg.encoder_global_width), cfg)
        self.part = MLP((cfg.encoder_out, cfg.part_code_width), cfg)

    def vertex_codes(self, graph: GraphBatch) -> Tensor:
        """Y: ΣN × (local + global)."""
        features = self.trunk(graph)
        glob = self.global_mlp(max_per_mesh(features, graph.offsets))
        return torch.cat([self.local_mlp(features), glob[graph.batch]], dim=1)

    def forward(self, graph: GraphBatch, h: Tensor) -> Tensor:
        """Part codes B×K×code; h: ΣN×K column-normalised weights of the graph's rest mesh."""
        pooled = art.pool_parts(h, self.vertex_codes(graph), graph.offsets)
        num_meshes, num_parts, width = pooled.shape
        return self.part(pooled.reshape(-1, width)).reshape(num_meshes, num_parts, -1)


class Decoder(nn.Module):
    """g_d per part: [Z^s − Z̄^s, Z̄^t, T^s] → Linear → ReLU → ... → Linear → 7 (no BN)."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        widths = (cfg.decoder_in,) + tuple(cfg.decoder_widths) + (7,)
        self.num_layers = len(widths) - 1
        for layer, (a, b) in enumerate(zip(widths[:-1], widths[1:])):
            self.add_module(f"lin{layer}", nn.Linear(a, b))
        if cfg.decoder_residual:
            last = getattr(self, f"lin{self.num_layers - 1}")
            nn.init.zeros_(last.weight)
            nn.init.zeros_(last.bias)

    def forward(self, x: Tensor) -> Tensor:
        for layer in range(self.num_layers):
            x = getattr(self, f"lin{layer}")(x)
            if layer + 1 < self.num_layers:
                x = torch.relu(x)
        return x


def compose_residual(raw: Tensor, source: Tensor) -> Tensor:
    """T̂ from a residual decoder output: t̂ = t^s + δt, q̂ = normalise((1,0,0,0) + δq) ⊗ q^s."""
    identity = torch.zeros_like(raw[..., 3:])
    identity[..., 0] = 1
    dq = identity + raw[..., 3:]
    q = art.quaternion_multiply(dq / dq.norm(dim=-1, keepdim=True).clamp_min(1e-12), source[..., 3:])
    return torch.cat([source[..., :3] + raw[..., :3], q], dim=-1)


@dataclass
class RestEncoding:
    """Everything that depends only on a batch of rest meshes (cacheable per mesh)."""

    graph: GraphBatch
    weights: Tensor  # ΣN×K W (softmax rows)
    h: Tensor  # ΣN×K column-normalised W
    labels: Tensor  # ΣN argmax part
    centres: Tensor  # B×K×3 rest soft centres C = Hᵀ v̄
    codes: Tensor  # B×K×code Z̄

    @property
    def vertices(self) -> Tensor:
        return self.graph.positions


@dataclass
class TransferResult:
    vertices: Tensor  # ΣN_t×3 reposed target (normalised frame of the target rest)
    source_transforms: Tensor  # B×K×7 T^s (no gradient)
    decoder_out: Tensor  # B×K×7 raw decoder output
    transforms: Tensor  # B×K×7 T̂^t, unit quaternion (the decoder's)
    source_codes: Tensor  # B×K×code Z^s
    # B×K×7 what poses the target: T̂^t with the parts the source lacks attached to their
    # nearest present ancestor (ModelConfig.part_parents; T̂^t itself without a template).
    applied: Tensor


class PoseTransferModel(nn.Module):
    """Skinning predictor + mesh encoder + decoder wired as in docs/network.md."""

    def __init__(self, cfg: ModelConfig) -> None:
        super().__init__()
        self.cfg = cfg
        self.predictor = SkinningPredictor(cfg)
        self.encoder = MeshEncoder(cfg)
        self.decoder = Decoder(cfg)

    def encode_rest(self, graph: GraphBatch) -> RestEncoding:
        """W, H, C, Z̄ of rest meshes (predictor and encoder on the same batch)."""
        weights = self.predictor(graph)
        h = art.part_weights(weights, graph.batch, graph.num_meshes, self.cfg.part_weight_eps)
        centres = art.pool_parts(h, graph.positions, graph.offsets)
        codes = self.encoder(graph, h)
        return RestEncoding(graph, weights, h, weights.argmax(dim=1), centres, codes)

    def decode(self, source_codes: Tensor, source_rest_codes: Tensor, target_rest_codes: Tensor,
               source_transforms: Tensor) -> tuple[Tensor, Tensor]:
        """(raw decoder output, T̂) per part, all B×K×·."""
        inp = torch.cat(
            [source_codes - source_rest_codes, target_rest_codes, source_transforms], dim=-1
        )
        raw = self.decoder(inp)
        if self.cfg.decoder_residual:
            return raw, compose_residual(raw, source_transforms)
        q = raw[..., 3:]
        return raw, torch.cat([raw[..., :3], q / q.norm(dim=-1, keepdim=True).clamp_min(1e-12)], -1)

    def transfer(
        self, source: RestEncoding, source_posed: GraphBatch, target: RestEncoding
    ) -> TransferResult:
        """Reposes each target b like source_posed b (same vertex order as source b's rest)."""
        t_s, _ = art.analytic_transforms(
            source.vertices, source_posed.positions, source.h, source.labels,
            source.graph.batch, source.graph.offsets,
        )  # fmt: skip
        z_s = self.encoder(source_posed, source.h)
        raw, t_hat = self.decode(z_s, source.codes, target.codes, t_s)
        applied = self.attach_absent(self.source_presence(source), target.centres, t_hat)
        vertices = self.apply_transforms(target, applied)
        return TransferResult(vertices, t_s, raw, t_hat, z_s, applied)

    def source_presence(self, source: RestEncoding) -> Tensor:
        """B×K: the parts each source rest mesh has (articulation.present_parts)."""
        return art.present_parts(source.labels, self.cfg.num_parts, source.graph.offsets)

    def attach_absent(self, present: Tensor, target_centres: Tensor, transforms: Tensor) -> Tensor:
        """transforms (B×K×7) with the parts the source lacks (present B×K false) following
        their template ancestors (articulation.attach_absent_parts); unchanged for a model
        without a template. Applies to the analytic transforms T^s as to T̂."""
        if not self.cfg.part_parents:
            return transforms
        return art.attach_absent_parts(transforms, present, list(self.cfg.part_parents),
                                       target_centres)

    @staticmethod
    def apply_transforms(target: RestEncoding, transforms: Tensor) -> Tensor:
        """LBS of the target rest with per-part [t, q] (B×K×7), target W and C."""
        rot, trans = art.transforms_to_rt(transforms)
        return art.linear_blend_skinning(
            target.vertices, target.weights, target.centres, rot, trans, target.graph.offsets
        )

    def forward(
        self, source_rest: GraphBatch, source_posed: GraphBatch, target_rest: GraphBatch
    ) -> TransferResult:
        return self.transfer(self.encode_rest(source_rest), source_posed,
                             self.encode_rest(target_rest))


def num_parameters(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
