// Propagation macros for absl::Status / absl::StatusOr (the draco/abseil idiom).
//
//   RIGLESS_RETURN_IF_ERROR(DoThing());                 // returns the status if not ok
//   RIGLESS_ASSIGN_OR_RETURN(Mesh mesh, ReadMesh(path)); // declares `mesh` or returns the error
#pragma once

#include "absl/status/status.h"
#include "absl/status/statusor.h"

#define RIGLESS_STATUS_CONCAT_INNER_(a, b) a##b
#define RIGLESS_STATUS_CONCAT_(a, b) RIGLESS_STATUS_CONCAT_INNER_(a, b)

#define RIGLESS_RETURN_IF_ERROR(expr)                  \
  do {                                                 \
    const ::absl::Status rigless_status_ = (expr);     \
    if (!rigless_status_.ok()) return rigless_status_; \
  } while (0)

#define RIGLESS_ASSIGN_OR_RETURN_IMPL_(tmp, lhs, expr) \
  auto tmp = (expr);                                   \
  if (!tmp.ok()) return std::move(tmp).status();       \
  lhs = std::move(tmp).value()

#define RIGLESS_ASSIGN_OR_RETURN(lhs, expr) \
  RIGLESS_ASSIGN_OR_RETURN_IMPL_(RIGLESS_STATUS_CONCAT_(rigless_statusor_, __LINE__), lhs, expr)
