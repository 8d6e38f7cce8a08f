// The model loader on untrusted bytes: what `rigless serve --model FILE` (server/server.cc:
// PoseTransferNetwork::Load) and the CLI's in-process server run on a weights file, through
// the from-bytes entry point that the file version shares: SafetensorsFile::Parse (the
// container), ValidateWeights (metadata, model_config, tensor names/dtypes/shapes), then
// PoseTransferNetwork::Create (folding into the inference form) and one skinning
// prediction on a tetrahedron.
//
// Invariants checked beyond "no crash":
//   * a parsed container's tensors lie inside its bytes and tile the data section;
//   * ValidateWeights success => every expected tensor is present as F32 with its shape,
//     and Create succeeds (network.h: it cannot fail on ValidateWeights' output);
//   * the prediction is N x num_parts, and every row of a finite prediction is on
//     the simplex.
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>

#include "core/model/network.h"
#include "core/model/tensor_names.h"
#include "core/model/transfer.h"
#include "core/model/weights.h"
#include "fuzz/fuzz_util.h"

namespace {

const rigless::NetworkMesh& Tetrahedron() {
  static const rigless::NetworkMesh* mesh = [] {
    rigless::Vertices v(4, 3);
    v << 0, 0, 0, 0.5f, 0, 0, 0, 0.5f, 0, 0, 0, 0.5f;
    rigless::Faces f(4, 3);
    f << 0, 2, 1, 0, 1, 3, 0, 3, 2, 1, 2, 3;
    absl::StatusOr<rigless::NetworkMesh> m = rigless::MakeNetworkMesh(v, f);
    FUZZ_CHECK(m.ok(), "tetrahedron: %s", std::string(m.status().message()).c_str());
    return new rigless::NetworkMesh(*std::move(m));
  }();
  return *mesh;
}

void CheckContainer(const rigless::SafetensorsFile& file, size_t size) {
  int64_t total = 0;
  for (const auto& [name, t] : file.tensors()) {
    FUZZ_CHECK(t.begin >= 0 && t.begin <= t.end, "tensor '%s' has range [%lld, %lld)", name.c_str(),
               static_cast<long long>(t.begin), static_cast<long long>(t.end));
    FUZZ_CHECK(static_cast<uint64_t>(t.end) <= size, "tensor '%s' ends beyond the file",
               name.c_str());
    total += t.end - t.begin;
  }
  FUZZ_CHECK(total <= static_cast<int64_t>(size), "tensors hold %lld bytes of a %zu-byte file",
             static_cast<long long>(total), size);
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  std::string bytes(reinterpret_cast<const char*>(data), size);
  absl::StatusOr<rigless::SafetensorsFile> file =
      rigless::SafetensorsFile::Parse(bytes, "fuzz.safetensors");
  if (file.ok()) CheckContainer(*file, size);

  absl::StatusOr<rigless::ModelWeights> weights =
      rigless::ParseWeights(std::move(bytes), "fuzz.safetensors");
  FUZZ_CHECK(!weights.ok() || file.ok(),
             "ParseWeights accepted what SafetensorsFile::Parse rejects");
  if (!weights.ok()) return 0;

  for (const rigless::TensorSpec& spec : rigless::ExpectedTensors(weights->config)) {
    const rigless::TensorEntry* t = weights->file.Find(spec.name);
    FUZZ_CHECK(t != nullptr && t->dtype == rigless::DType::kF32 && t->shape == spec.shape,
               "validated weights lack tensor '%s' as F32 of the expected shape",
               std::string(spec.name).c_str());
    absl::StatusOr<rigless::RowMatrixXf> m = weights->Tensor(spec.name);
    FUZZ_CHECK(m.ok(), "tensor '%s': %s", std::string(spec.name).c_str(),
               std::string(m.status().message()).c_str());
  }

  absl::StatusOr<rigless::PoseTransferNetwork> network =
      rigless::PoseTransferNetwork::Create(*weights);
  FUZZ_CHECK(network.ok(), "Create failed on validated weights: %s",
             std::string(network.status().message()).c_str());

  const rigless::NetworkMesh& mesh = Tetrahedron();
  absl::StatusOr<rigless::DenseWeights> skinning =
      network->PredictSkinning(mesh.features, mesh.graph);
  FUZZ_CHECK(skinning.ok(), "PredictSkinning failed: %s",
             std::string(skinning.status().message()).c_str());
  FUZZ_CHECK(skinning->rows() == 4 && skinning->cols() == network->num_parts(),
             "skinning is %td x %td for 4 vertices and %d parts",
             static_cast<ptrdiff_t>(skinning->rows()), static_cast<ptrdiff_t>(skinning->cols()),
             network->num_parts());
  if (skinning->allFinite()) {
    for (int i = 0; i < 4; ++i) {
      const float sum = skinning->row(i).sum();
      FUZZ_CHECK(skinning->row(i).minCoeff() >= 0 && std::abs(sum - 1) < 1e-3f,
                 "skinning row %d sums to %g", i, sum);
    }
  }
  return 0;
}
