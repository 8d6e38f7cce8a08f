// The one boundary where rigless errors become gRPC statuses.
//
// Every error the service returns carries, besides code and message, a google.rpc.Status
// in the `grpc-status-details-bin` trailer whose details hold one rigless.v1.ErrorDetail
// (reason, missing mesh ids, field, frame index, limit), so clients act on it without
// parsing messages.
#pragma once

#include <grpcpp/support/status.h>

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "rigless/v1/rigless.pb.h"

namespace rigless::server {

// Reason codes of ErrorDetail (rigless.proto lists them).
inline constexpr char kMeshNotFound[] = "MESH_NOT_FOUND";
inline constexpr char kHashMismatch[] = "HASH_MISMATCH";
inline constexpr char kInvalidMesh[] = "INVALID_MESH";
inline constexpr char kInvalidFrame[] = "INVALID_FRAME";
inline constexpr char kFrameOutOfOrder[] = "FRAME_OUT_OF_ORDER";
inline constexpr char kLimitExceeded[] = "LIMIT_EXCEEDED";
inline constexpr char kQueueFull[] = "QUEUE_FULL";
inline constexpr char kUnauthenticated[] = "UNAUTHENTICATED";
inline constexpr char kInvalidRequest[] = "INVALID_REQUEST";
inline constexpr char kShuttingDown[] = "SHUTTING_DOWN";
inline constexpr char kInternal[] = "INTERNAL";

grpc::Status MakeError(grpc::StatusCode code, const std::string& message, v1::ErrorDetail detail);

// Same code and message as `status` (absl and gRPC codes share their numbers).
grpc::Status FromAbsl(const absl::Status& status, v1::ErrorDetail detail);

v1::ErrorDetail Detail(const std::string& reason);

grpc::Status MeshNotFound(const std::vector<std::string>& missing_ids);

}  // namespace rigless::server
