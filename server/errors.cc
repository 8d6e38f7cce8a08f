#include "server/errors.h"

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace rigless::server {

v1::ErrorDetail Detail(const std::string& reason) {
  v1::ErrorDetail detail;
  detail.set_reason(reason);
  return detail;
}

grpc::Status MeshNotFound(const std::vector<std::string>& missing_ids) {
  v1::ErrorDetail detail = Detail(wire::kMeshNotFound);
  for (const std::string& id : missing_ids) detail.add_missing_mesh_ids(id);
  return MakeError(
      grpc::StatusCode::NOT_FOUND,
      absl::StrCat(missing_ids.size() == 1 ? "mesh " : "meshes ", absl::StrJoin(missing_ids, ", "),
                   " not cached on this replica; upload and retry"),
      std::move(detail));
}

}  // namespace rigless::server
