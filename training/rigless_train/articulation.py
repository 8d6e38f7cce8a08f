"""The articulation model: part weights H, part centres, per-part rigid fits (Kabsch),
quaternions and linear blend skinning. Batched over meshes of different sizes.

Transforms are encoded per part as 7 numbers [t(3), q(4)] with q = (w, x, y, z), a unit
Hamilton quaternion with w >= 0 for the analytic fits. A part moves its rest vertices as
    v = R (v̄ - C) + C + t,
C the part's soft centre in the rest pose (docs/network.md).
"""

from __future__ import annotations

import torch
from torch import Tensor

# Kabsch treats a part as degenerate (identity rotation) below these limits, in the
# normalised frame (height 1): fewer vertices than this, or a cross-covariance whose second
# singular value is below KABSCH_REL_EPS × the first (points on a line: the rotation about
# the line is undetermined) or whose first singular value is below KABSCH_ABS_EPS.
KABSCH_MIN_VERTICES = 3
KABSCH_REL_EPS = 1e-6
KABSCH_ABS_EPS = 1e-12


def part_weights(weights: Tensor, batch: Tensor, num_meshes: int, eps: float) -> Tensor:
    """H = W normalised per mesh and column: H_ik = W_ik / (Σ_{j in mesh} W_jk + eps).

    weights: ΣN×K, batch: ΣN mesh index. Returns ΣN×K."""
    k = weights.shape[1]
    sums = torch.zeros(num_meshes, k, dtype=weights.dtype, device=weights.device)
    sums = sums.index_add(0, batch, weights)
    return weights / (sums + eps)[batch]


def pool_parts(h: Tensor, values: Tensor, offsets: list[int]) -> Tensor:
    """Per mesh Hᵀ·values: h ΣN×K, values ΣN×C → B×K×C (one GEMM per mesh)."""
    return torch.stack(
        [h[a:b].transpose(0, 1) @ values[a:b] for a, b in zip(offsets[:-1], offsets[1:])]
    )


def quaternion_to_matrix(q: Tensor, eps: float = 1e-12) -> Tensor:
    """...×4 quaternions (w, x, y, z), normalised here, → ...×3×3 rotation matrices."""
    q = q / q.norm(dim=-1, keepdim=True).clamp_min(eps)
    w, x, y, z = q.unbind(-1)
    rows = [
        1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
        2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
        2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
    ]  # fmt: skip
    return torch.stack(rows, dim=-1).reshape(q.shape[:-1] + (3, 3))


def matrix_to_quaternion(r: Tensor) -> Tensor:
    """...×3×3 rotation matrices → ...×4 unit quaternions (w, x, y, z) with w >= 0.

    Shepperd's method: of the four candidate formulas the one with the largest diagonal-based
    magnitude is used, so no division by a small number happens."""
    m = r
    trace = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    cands = torch.stack(
        [
            torch.stack(
                [1 + trace, m[..., 2, 1] - m[..., 1, 2], m[..., 0, 2] - m[..., 2, 0],
                 m[..., 1, 0] - m[..., 0, 1]], -1),
            torch.stack(
                [m[..., 2, 1] - m[..., 1, 2], 1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2],
                 m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]], -1),
            torch.stack(
                [m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0],
                 1 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2], m[..., 1, 2] + m[..., 2, 1]], -1),
            torch.stack(
                [m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0],
                 m[..., 1, 2] + m[..., 2, 1], 1 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2]], -1),
        ],
        dim=-2,
    )  # fmt: skip
    # Candidate c has component c equal to 4·q_c², i.e. the largest is best conditioned.
    diag = torch.stack(
        [1 + trace, 1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2],
         1 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2],
         1 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2]], -1)  # fmt: skip
    best = diag.argmax(dim=-1)
    q = torch.gather(cands, -2, best[..., None, None].expand(best.shape + (1, 4))).squeeze(-2)
    q = q / q.norm(dim=-1, keepdim=True)
    return torch.where(q[..., :1] < 0, -q, q)


def quaternion_multiply(a: Tensor, b: Tensor) -> Tensor:
    """Hamilton product a ⊗ b of ...×4 quaternions (w, x, y, z): rotate by b, then by a."""
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        dim=-1,
    )


def kabsch_rotations(
    rest: Tensor,
    posed: Tensor,
    rest_centres: Tensor,
    posed_centres: Tensor,
    labels: Tensor,
    batch: Tensor,
    num_meshes: int,
    num_parts: int,
) -> Tensor:
    """Per-part rotation R_k minimising Σ_{i: label_i = k} ‖R_k (v̄_i − C_k) − (v_i − C'_k)‖².

    rest/posed: ΣN×3 vertices, rest_centres/posed_centres: B×K×3 soft centres (C, C'),
    labels: ΣN argmax part per vertex. Returns B×K×3×3 proper rotations (det = +1, reflections
    corrected) in the input dtype; parts with < KABSCH_MIN_VERTICES vertices or a degenerate
    cross-covariance get the identity. Computed in float64 for stable SVDs. No gradient.
    """
    with torch.no_grad():
        dtype = rest.dtype
        slot = batch * num_parts + labels  # flat (mesh, part) slot per vertex
        p = (rest - rest_centres.reshape(-1, 3)[slot]).double()
        q = (posed - posed_centres.reshape(-1, 3)[slot]).double()
        # Cross-covariance M_k = Σ q_i p_iᵀ; with M = U S Vᵀ, R = U diag(1, 1, d) Vᵀ.
        outer = (q[:, :, None] * p[:, None, :]).reshape(-1, 9)
        slots = num_meshes * num_parts
        cov = torch.zeros(slots, 9, dtype=torch.float64, device=rest.device)
        cov = cov.index_add(0, slot, outer).reshape(slots, 3, 3)
        counts = torch.zeros(slots, dtype=torch.int64, device=rest.device)
        counts = counts.index_add(0, slot, torch.ones_like(slot))
        u, s, vh = torch.linalg.svd(cov)
        d = torch.sign(torch.linalg.det(u @ vh))
        d = torch.where(d == 0, torch.ones_like(d), d)
        fix = torch.ones(slots, 3, dtype=torch.float64, device=rest.device)
        fix[:, 2] = d
        rot = u @ (fix[:, :, None] * vh)
        ok = (
            (counts >= KABSCH_MIN_VERTICES)
            & (s[:, 0] > KABSCH_ABS_EPS)
            & (s[:, 1] > KABSCH_REL_EPS * s[:, 0])
        )
        eye = torch.eye(3, dtype=torch.float64, device=rest.device).expand_as(rot)
        rot = torch.where(ok[:, None, None], rot, eye)
        return rot.to(dtype).reshape(num_meshes, num_parts, 3, 3)


def diffuse_weights(weights: Tensor, edge_index: Tensor, in_degree: Tensor, steps: int) -> Tensor:
    """W after `steps` rounds of w_i <- mean of w_j over the incoming edges of i (one-ring
    neighbours and the self-loop): convex combinations, so rows stay on the simplex."""
    senders, receivers = edge_index[0], edge_index[1]
    for _ in range(steps):
        summed = torch.zeros_like(weights).index_add_(0, receivers, weights[senders])
        weights = summed / in_degree[:, None].to(weights.dtype)
    return weights


def present_parts(labels: Tensor, num_parts: int, offsets: list[int]) -> Tensor:
    """B×K bool: parts with at least KABSCH_MIN_VERTICES argmax vertices in each mesh (the
    parts whose motion the analytic fit can see)."""
    out = []
    for lo, hi in zip(offsets[:-1], offsets[1:]):
        out.append(torch.bincount(labels[lo:hi], minlength=num_parts) >= KABSCH_MIN_VERTICES)
    return torch.stack(out)


def attach_absent_parts(transforms: Tensor, present: Tensor, parents: list[int],
                        target_centres: Tensor) -> Tensor:
    """[t, q] per part (B×K×7, about the target's centres C) where every part absent from the
    source (present B×K false) moves rigidly with its nearest present ancestor a in the part
    template: R_k = R_a, t_k = R_a (C_k − C_a) + C_a + t_a − C_k. Parts without a present
    ancestor keep their transform."""
    out = transforms.clone()
    rot = quaternion_to_matrix(transforms[..., 3:])
    for b in range(transforms.shape[0]):
        for k in range(transforms.shape[1]):
            if bool(present[b, k]):
                continue
            a = parents[k]
            while a >= 0 and not bool(present[b, a]):
                a = parents[a]
            if a < 0:
                continue
            c_k, c_a = target_centres[b, k], target_centres[b, a]
            out[b, k, :3] = rot[b, a] @ (c_k - c_a) + c_a + transforms[b, a, :3] - c_k
            out[b, k, 3:] = transforms[b, a, 3:]
    return out


def analytic_transforms(
    rest: Tensor,
    posed: Tensor,
    h: Tensor,
    labels: Tensor,
    batch: Tensor,
    offsets: list[int],
) -> tuple[Tensor, Tensor]:
    """T^s of docs/network.md: per-part [t, q] (B×K×7) and rest soft centres C (B×K×3).

    t = H-weighted centre of the posed vertices minus that of the rest vertices; q = Kabsch
    rotation over the vertices whose argmax part is k (see kabsch_rotations). No gradient."""
    with torch.no_grad():
        num_meshes, num_parts = len(offsets) - 1, h.shape[1]
        centres = pool_parts(h, rest, offsets)
        posed_centres = pool_parts(h, posed, offsets)
        rot = kabsch_rotations(
            rest, posed, centres, posed_centres, labels, batch, num_meshes, num_parts
        )
        quat = matrix_to_quaternion(rot)
        return torch.cat([posed_centres - centres, quat], dim=-1), centres


def linear_blend_skinning(
    rest: Tensor,
    weights: Tensor,
    centres: Tensor,
    rotations: Tensor,
    translations: Tensor,
    offsets: list[int],
) -> Tensor:
    """v_i = Σ_k W_ik (R_k (v̄_i − C_k) + C_k + t_k), batched.

    rest ΣN×3, weights ΣN×K, centres B×K×3, rotations B×K×3×3, translations B×K×3 → ΣN×3.
    Evaluated as blended affine maps: (Σ_k W_ik R_k) v̄_i + Σ_k W_ik (C_k + t_k − R_k C_k),
    one K×12 GEMM per mesh (equal to linear_blend_skinning_reference up to rounding)."""
    offset = centres + translations - (rotations @ centres[..., None]).squeeze(-1)
    affine = torch.cat([rotations.flatten(-2), offset], dim=-1)  # B×K×12
    out = []
    for b, (lo, hi) in enumerate(zip(offsets[:-1], offsets[1:])):
        blended = weights[lo:hi] @ affine[b]  # N×12
        r = blended[:, :9].reshape(-1, 3, 3)
        out.append((r @ rest[lo:hi, :, None]).squeeze(-1) + blended[:, 9:])
    return torch.cat(out)


def linear_blend_skinning_reference(
    rest: Tensor, weights: Tensor, centres: Tensor, rotations: Tensor, translations: Tensor
) -> Tensor:
    """REFERENCE LBS for one mesh, literally Σ_k W_ik (R_k (v̄_i − C_k) + C_k + t_k).

    rest N×3, weights N×K, centres K×3, rotations K×3×3, translations K×3."""
    local = rest[:, None, :] - centres[None]  # N×K×3
    moved = torch.einsum("kab,nkb->nka", rotations, local) + (centres + translations)[None]
    return (weights[:, :, None] * moved).sum(dim=1)


def transforms_to_rt(transforms: Tensor) -> tuple[Tensor, Tensor]:
    """...×7 [t, q] → (rotations ...×3×3, translations ...×3); q normalised here."""
    return quaternion_to_matrix(transforms[..., 3:]), transforms[..., :3]


def farthest_point_sampling(points: Tensor, count: int, start: int = 0) -> Tensor:
    """Indices of `count` farthest-point samples of N×3 points (all N if count >= N),
    deterministic from `start`."""
    n = points.shape[0]
    if count >= n:
        return torch.arange(n, device=points.device)
    chosen = torch.empty(count, dtype=torch.int64, device=points.device)
    dist = torch.full((n,), float("inf"), dtype=points.dtype, device=points.device)
    current = start
    for s in range(count):
        chosen[s] = current
        dist = torch.minimum(dist, ((points - points[current]) ** 2).sum(dim=1))
        current = int(dist.argmax())
    return chosen
