#include "server/errors.h"

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "google/rpc/status.pb.h"

namespace rigless::server {

grpc::Status MakeError(grpc::StatusCode code, const std::string& message, v1::ErrorDetail detail) {
  google::rpc::Status rich;
  rich.set_code(static_cast<int>(code));
  rich.set_message(message);
  rich.add_details()->PackFrom(detail);
  return grpc::Status(code, message, rich.SerializeAsString());
}

grpc::Status FromAbsl(const absl::Status& status, v1::ErrorDetail detail) {
  return MakeError(static_cast<grpc::StatusCode>(status.code()), std::string(status.message()),
                   std::move(detail));
}

v1::ErrorDetail Detail(const std::string& reason) {
  v1::ErrorDetail detail;
  detail.set_reason(reason);
  return detail;
}

grpc::Status MeshNotFound(const std::vector<std::string>& missing_ids) {
  v1::ErrorDetail detail = Detail(kMeshNotFound);
  for (const std::string& id : missing_ids) detail.add_missing_mesh_ids(id);
  return MakeError(
      grpc::StatusCode::NOT_FOUND,
      absl::StrCat(missing_ids.size() == 1 ? "mesh " : "meshes ", absl::StrJoin(missing_ids, ", "),
                   " not cached on this replica; upload and retry"),
      std::move(detail));
}

}  // namespace rigless::server
