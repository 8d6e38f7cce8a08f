"""A batch of meshes as one graph: concatenated vertices, offset edges, a batch vector.

Conventions (shared with the C++ core, docs/weights-format.md):
- Positions are in the normalised frame of the mesh's rest pose (bbox centre at the origin,
  Y extent 1; posed frames use their rest mesh's centre and scale).
- `edge_index` is 2×E int64; column e is the directed edge j→i with j = edge_index[0, e]
  (sender, neighbour) and i = edge_index[1, e] (receiver). It holds every one-ring mesh edge
  in both directions plus one self-loop per vertex, so every vertex receives ≥ 1 message.
  Columns are sorted by receiver (the max-aggregation reduces contiguous segments); the order
  of senders within a receiver is free.

The normals and one-ring edges here are REFERENCE implementations in pure torch for tests and
synthetic data. Real meshes get both from the C++ core (pybind module in training/native/) so
that training and serving see identical graphs.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import torch
from torch import Tensor


@dataclass
class GraphBatch:
    """B meshes concatenated along the vertex axis (ΣN vertices in total)."""

    # ΣN×6 float: [position(3), unit normal(3)] per vertex.
    x: Tensor
    # 2×E int64, already offset into the concatenation (see module docstring).
    edge_index: Tensor
    # ΣN int64: mesh index of each vertex, non-decreasing.
    batch: Tensor
    # Python ints, length B+1: mesh b owns vertices offsets[b] .. offsets[b+1]-1.
    offsets: list[int]
    # ΣN int64 number of incoming edges per vertex (derived, >= 1).
    in_degree: Tensor = field(init=False)

    def __post_init__(self) -> None:
        receivers = self.edge_index[1]
        n = int(self.x.shape[0])
        if n != self.offsets[-1] or self.batch.shape[0] != n:
            raise ValueError(f"graph has {n} feature rows, offsets end at {self.offsets[-1]}, "
                             f"batch has {self.batch.shape[0]} entries")
        if receivers.numel() > 1 and not bool((receivers[1:] >= receivers[:-1]).all()):
            raise ValueError("edge_index must be sorted by receiver (row 1)")
        self.in_degree = torch.bincount(receivers, minlength=n)
        if self.in_degree.shape[0] != n or (n and int(self.in_degree.min()) < 1):
            raise ValueError("every vertex needs >= 1 incoming edge (self-loops) and receivers "
                             f"must be < {n}")

    @property
    def num_meshes(self) -> int:
        return len(self.offsets) - 1

    @property
    def num_vertices(self) -> int:
        return self.offsets[-1]

    @property
    def positions(self) -> Tensor:
        return self.x[:, :3]

    def slices(self) -> list[slice]:
        return [slice(a, b) for a, b in zip(self.offsets[:-1], self.offsets[1:])]

    def to(self, device: torch.device | str) -> GraphBatch:
        return GraphBatch(
            self.x.to(device), self.edge_index.to(device), self.batch.to(device), self.offsets
        )


def normalise_rest(vertices: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """Normalises a rest mesh: returns (normalised N×3, centre 3, scale ()).

    normalised = (v - centre) / scale with centre = bounding-box centre and scale = Y extent.
    Apply the same centre and scale to the mesh's posed frames. Raises ValueError for a mesh
    with zero height (a flat or empty mesh cannot be normalised by its height).
    """
    if vertices.ndim != 2 or vertices.shape[1] != 3 or vertices.shape[0] == 0:
        raise ValueError(f"rest vertices must be N×3 with N > 0, got {tuple(vertices.shape)}")
    lo = vertices.min(dim=0).values
    hi = vertices.max(dim=0).values
    centre = 0.5 * (lo + hi)
    scale = hi[1] - lo[1]
    if not bool(scale > 0):
        raise ValueError("rest mesh has zero Y extent (height); cannot normalise it")
    return (vertices - centre) / scale, centre, scale


def reference_vertex_normals(vertices: Tensor, faces: Tensor, eps: float = 1e-12) -> Tensor:
    """REFERENCE: unit vertex normals = normalised sum of the unit normals of incident faces.

    vertices: N×3 float, faces: M×3 int64 (counter-clockwise = outward). Degenerate faces
    contribute zero; a vertex whose sum is zero (isolated, or cancelling faces) gets a zero
    normal. Differentiable in `vertices` (used on predicted meshes in the cycle loss).
    """
    v0 = vertices[faces[:, 0]]
    v1 = vertices[faces[:, 1]]
    v2 = vertices[faces[:, 2]]
    face_normal = torch.linalg.cross(v1 - v0, v2 - v0, dim=1)
    length = face_normal.norm(dim=1, keepdim=True)
    unit = face_normal / length.clamp_min(eps)
    summed = torch.zeros_like(vertices)
    for corner in range(3):
        summed = summed.index_add(0, faces[:, corner], unit)
    return summed / summed.norm(dim=1, keepdim=True).clamp_min(eps)


def reference_one_ring_edges(faces: Tensor, num_vertices: int) -> Tensor:
    """REFERENCE: 2×E int64 directed edges of a mesh: every face edge in both directions,
    deduplicated, plus one self-loop per vertex; sorted by receiver, then sender."""
    if faces.numel() and (int(faces.min()) < 0 or int(faces.max()) >= num_vertices):
        raise ValueError(
            f"face index out of range [0, {num_vertices}): min {int(faces.min())}, "
            f"max {int(faces.max())}"
        )
    faces = faces.to(torch.int64)
    a = faces[:, [0, 1, 2]].reshape(-1)
    b = faces[:, [1, 2, 0]].reshape(-1)
    loops = torch.arange(num_vertices, dtype=torch.int64, device=faces.device)
    senders = torch.cat([a, b, loops])
    receivers = torch.cat([b, a, loops])
    key = torch.unique(receivers * num_vertices + senders)  # sorted
    return torch.stack([key % num_vertices, key // num_vertices])


def undirected_edges(edge_index: Tensor) -> Tensor:
    """2×U edges with sender < receiver (each mesh edge once, self-loops dropped)."""
    keep = edge_index[0] < edge_index[1]
    return edge_index[:, keep]


def vertex_features(positions: Tensor, faces: Tensor) -> Tensor:
    """N×6 features [position, unit normal] of one mesh (normals recomputed on this frame)."""
    return torch.cat([positions, reference_vertex_normals(positions, faces)], dim=1)


def collate_graphs(
    positions: list[Tensor], faces: list[Tensor], edges: list[Tensor]
) -> GraphBatch:
    """Concatenates meshes into one GraphBatch.

    positions[b]: N_b×3 (normalised), faces[b]: M_b×3 int64, edges[b]: 2×E_b local indices
    (from reference_one_ring_edges or the C++ core). Normals are computed per mesh on the given
    positions, so a posed frame gets its own normals. All tensors must share one device.
    """
    if not (len(positions) == len(faces) == len(edges)) or not positions:
        raise ValueError("collate_graphs needs the same, non-zero number of meshes in each list")
    offsets = [0]
    for p in positions:
        offsets.append(offsets[-1] + int(p.shape[0]))
    device = positions[0].device
    x = torch.cat([vertex_features(p, f) for p, f in zip(positions, faces)])
    edge_index = torch.cat([e + off for e, off in zip(edges, offsets[:-1])], dim=1)
    batch = torch.repeat_interleave(
        torch.arange(len(positions), device=device),
        torch.tensor([int(p.shape[0]) for p in positions], device=device),
    )
    return GraphBatch(x=x, edge_index=edge_index, batch=batch, offsets=offsets)


def concat_graphs(graphs: list[GraphBatch]) -> GraphBatch:
    """One GraphBatch holding the meshes of `graphs` in order."""
    offsets = [0]
    edges, batches = [], []
    mesh_base = 0
    for g in graphs:
        base = offsets[-1]
        edges.append(g.edge_index + base)
        batches.append(g.batch + mesh_base)
        mesh_base += g.num_meshes
        offsets.extend(base + o for o in g.offsets[1:])
    return GraphBatch(
        torch.cat([g.x for g in graphs]), torch.cat(edges, dim=1), torch.cat(batches), offsets
    )


def split_graph(graph: GraphBatch, meshes: list[int]) -> list[GraphBatch]:
    """Inverse of concat_graphs: consecutive groups of meshes[0], meshes[1], ... meshes."""
    out = []
    first = 0
    for count in meshes:
        lo, hi = graph.offsets[first], graph.offsets[first + count]
        receivers = graph.edge_index[1]
        keep = (receivers >= lo) & (receivers < hi)
        out.append(
            GraphBatch(
                graph.x[lo:hi],
                graph.edge_index[:, keep] - lo,
                graph.batch[lo:hi] - first,
                [o - lo for o in graph.offsets[first : first + count + 1]],
            )
        )
        first += count
    if first != graph.num_meshes:
        raise ValueError(f"split_graph: groups cover {first} meshes, graph has {graph.num_meshes}")
    return out
