// The service's errors (the conversion itself is wire/'s, ToGrpcStatus and MakeError): an
// ErrorDetail of a reason, and the NOT_FOUND that names missing meshes.
#pragma once

#include <grpcpp/support/status.h>

#include <string>
#include <vector>

#include "rigless/v1/rigless.pb.h"
#include "wire/wire.h"

namespace rigless::server {

using wire::MakeError;
using wire::ToGrpcStatus;

v1::ErrorDetail Detail(const std::string& reason);

grpc::Status MeshNotFound(const std::vector<std::string>& missing_ids);

}  // namespace rigless::server
