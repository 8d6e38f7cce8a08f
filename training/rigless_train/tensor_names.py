"""THE definition of the tensor names and shapes of a weights file (Python side).

docs/weights-format.md documents the same list; the C++ loader has its own copy and a test
compares the two. Names are flat and explicit; all tensors are float32:
  <mlp>.lin{l}.weight  out×in     <mlp>.lin{l}.bias  out
  <mlp>.bn{l}.weight / .bias / .running_mean / .running_var   out (raw, not folded)
"""

from __future__ import annotations

from rigless_train.config import ModelConfig

BN_FIELDS = ("weight", "bias", "running_mean", "running_var")


def _linear(prefix: str, c_in: int, c_out: int) -> dict[str, tuple[int, ...]]:
    return {f"{prefix}.weight": (c_out, c_in), f"{prefix}.bias": (c_out,)}


def _bn(prefix: str, c: int) -> dict[str, tuple[int, ...]]:
    return {f"{prefix}.{field}": (c,) for field in BN_FIELDS}


def _mlp(prefix: str, widths: tuple[int, ...]) -> dict[str, tuple[int, ...]]:
    """MLP[w0, w1, ...]: lin{l} (w_{l+1}×w_l) then bn{l} (w_{l+1})."""
    out: dict[str, tuple[int, ...]] = {}
    for layer, (a, b) in enumerate(zip(widths[:-1], widths[1:])):
        out.update(_linear(f"{prefix}.lin{layer}", a, b))
        out.update(_bn(f"{prefix}.bn{layer}", b))
    return out


def trunk_tensors(prefix: str, cfg: ModelConfig) -> dict[str, tuple[int, ...]]:
    """<prefix>.gcu{g}.edge.{lin0,bn0,lin1,bn1} and <prefix>.gcu{g}.mlp.{lin0,bn0}.

    edge.lin0.weight is C_out × 2C_in: columns [0, C_in) multiply x_i, [C_in, 2C_in) x_j − x_i.
    """
    out: dict[str, tuple[int, ...]] = {}
    widths = (cfg.in_features,) + tuple(cfg.trunk_widths)
    for g, (c_in, c_out) in enumerate(zip(widths[:-1], widths[1:])):
        out.update(_mlp(f"{prefix}.gcu{g}.edge", (2 * c_in, c_out, c_out)))
        out.update(_mlp(f"{prefix}.gcu{g}.mlp", (c_out, c_out)))
    return out


def expected_tensors(cfg: ModelConfig) -> dict[str, tuple[int, ...]]:
    """Every tensor of a weights file for `cfg`, name → shape, in file order."""
    p0, p1, p2 = cfg.predictor_widths
    out: dict[str, tuple[int, ...]] = {}
    out.update(trunk_tensors("predictor.trunk", cfg))
    if cfg.predictor_global_width > 0:
        out.update(_mlp("predictor.global_mlp", (cfg.trunk_out, cfg.predictor_global_width)))
    out.update(_mlp("predictor.mlp0", (cfg.trunk_out + cfg.predictor_global_width, p0)))
    out.update(_mlp("predictor.mlp1", (p0, p1, p2)))
    out.update(_linear("predictor.out", p2, cfg.num_parts))
    out.update(trunk_tensors("encoder.trunk", cfg))
    out.update(_mlp("encoder.local_mlp", (cfg.trunk_out, cfg.encoder_local_width)))
    out.update(_mlp("encoder.global_mlp", (cfg.trunk_out, cfg.encoder_global_width)))
    out.update(_mlp("encoder.part", (cfg.encoder_out, cfg.part_code_width)))
    dec = (cfg.decoder_in,) + tuple(cfg.decoder_widths) + (7,)
    for layer, (a, b) in enumerate(zip(dec[:-1], dec[1:])):
        out.update(_linear(f"decoder.lin{layer}", a, b))
    return out


# Golden-file tensor names (docs/weights-format.md §Golden files); B = 1 mesh pair.
GOLDEN_INPUTS = (
    "input.source_rest.vertices",  # N_s×3 f32, normalised frame
    "input.source_rest.faces",  # M_s×3 i32
    "input.source_posed.vertices",  # N_s×3 f32 (source rest's normalisation)
    "input.target_rest.vertices",  # N_t×3 f32, normalised frame
    "input.target_rest.faces",  # M_t×3 i32
)
GOLDEN_OUTPUTS = (
    "graph.source_rest.features",  # N_s×6 [position, unit normal]
    "graph.source_posed.features",  # N_s×6
    "graph.target_rest.features",  # N_t×6
    "graph.source_rest.edge_index",  # 2×E_s i32 (row 0 sender j, row 1 receiver i)
    "graph.target_rest.edge_index",  # 2×E_t i32
    "source_rest.predictor_trunk",  # N_s×trunk_out, predictor trunk output
    "source_rest.encoder_trunk",  # N_s×trunk_out, encoder trunk output
    "source.W",  # N_s×K
    "target.W",  # N_t×K
    "source.C",  # K×3 rest soft centres
    "target.C",  # K×3
    "source_rest.Z",  # K×code  Z̄^s
    "source_posed.Z",  # K×code  Z^s
    "target_rest.Z",  # K×code  Z̄^t
    "T_s",  # K×7 [t, q wxyz]
    "decoder_out",  # K×7 raw decoder output
    "T_hat",  # K×7 [t, q wxyz], unit q
    "output.vertices",  # N_t×3 reposed target, normalised frame
)
