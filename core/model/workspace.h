// Per-call scratch memory of PoseTransferNetwork (network.h).
//
// The network itself is immutable and shared by threads; everything a forward
// pass writes lives here. A Workspace grows to the largest mesh it has seen and
// never shrinks, so a thread that keeps one avoids all per-call allocation of
// the E×C message buffers. Not thread-safe: one Workspace per concurrent call.
#pragma once

#include <Eigen/Core>
#include <array>
#include <cstddef>
#include <vector>

#include "core/base/matrix.h"

namespace rigless {

// Buffers of one forward pass; buffers with different slots never alias.
enum class WorkspaceSlot {
  kEdgeReceiver,  // N×C_out, (A − B) x_i + b₀
  kEdgeSender,    // N×C_out, B x_j
  kEdgeHidden,    // block of edges × C_out, first-layer messages
  kEdgeMessages,  // block of edges × C_out, second-layer messages
  kGcuEdgeOut,    // N×C_out, EdgeConv output inside a GCU
  kTrunkOut,      // N×T, trunk output F
  kHeadA,         // N×width, head activations (ping)
  kHeadB,         // N×width, head activations (pong)
  kCount,
};

class Workspace {
 public:
  // A rows×cols row-major view of `slot`'s storage, valid until the next call
  // for the same slot; contents are unspecified.
  Eigen::Map<RowMatrixXf> Matrix(WorkspaceSlot slot, Eigen::Index rows, Eigen::Index cols) {
    std::vector<float>& buffer = buffers_[static_cast<size_t>(slot)];
    const size_t need = static_cast<size_t>(rows * cols);
    if (buffer.size() < need) buffer.resize(need);
    return Eigen::Map<RowMatrixXf>(buffer.data(), rows, cols);
  }

  // Bytes currently held.
  size_t bytes() const {
    size_t total = 0;
    for (const auto& b : buffers_) total += b.size() * sizeof(float);
    return total;
  }

 private:
  std::array<std::vector<float>, static_cast<size_t>(WorkspaceSlot::kCount)> buffers_;
};

}  // namespace rigless
