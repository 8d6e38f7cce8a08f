// Content-addressed cache of meshes: the uploaded Draco bytes and their prepared form
// (core/retarget PreparedMesh: proxy, skinning, part codes), keyed by mesh id (the hex
// SHA-256 of the bytes).
//
// Two budgets, both in bytes and LRU: uploads are small and let a replica rebuild a
// prepared mesh that was evicted without asking the client again; prepared meshes are the
// expensive part. A prepared mesh handed out by Get/Insert is pinned for as long as the
// caller holds the handle (a stream keeps its source and target pinned): eviction skips
// pinned entries, so the cache may exceed its budget while everything is in use, never
// drop a mesh in use. Concurrent misses for one id build once; the other callers wait for
// that build and share its result (or its error) — except a build its own caller stopped
// (PrepareControl: CANCELLED or DEADLINE_EXCEEDED), after which the others build again
// rather than inherit someone else's cancellation.
//
// Insert and Get may run a build and so block for as long as one takes: the server calls
// them only from its preparation threads (server/prepare_queue.h). Peek never blocks.
// Thread-safe. Handles may outlive the cache.
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>

#include "absl/status/statusor.h"
#include "core/retarget/retargeter.h"

namespace rigless::server {

struct MeshCacheOptions {
  // Budget of uploaded Draco bytes. Default 256 MiB (≈ 2,000 meshes of 30k vertices).
  size_t upload_budget_bytes = size_t{256} << 20;
  // Budget of prepared meshes (PreparedMesh::ByteSize). Default 2 GiB.
  size_t prepared_budget_bytes = size_t{2} << 30;
};

struct MeshCacheStats {
  uint64_t hits = 0;        // Get found the prepared mesh
  uint64_t misses = 0;      // Get had to build (from a cached upload) or found nothing
  uint64_t builds = 0;      // preparations run (uploads and rebuilds)
  uint64_t evictions = 0;   // entries (upload or prepared) dropped for the budgets
  size_t upload_bytes = 0;  // held now
  size_t prepared_bytes = 0;
  size_t prepared_entries = 0;
  size_t pinned_entries = 0;
};

// Pins the prepared mesh while alive.
using PreparedHandle = std::shared_ptr<const PreparedMesh>;

class MeshCache {
 public:
  // Decodes Draco bytes and prepares the mesh; `id` names it in errors. `control` is the
  // caller's of Insert/Get (poll it between stages: Retargeter::PrepareMesh does).
  using Builder = std::function<absl::StatusOr<std::shared_ptr<const PreparedMesh>>(
      const std::string& id, const std::string& draco_bytes, const PrepareControl& control)>;

  MeshCache(const MeshCacheOptions& options, Builder builder);
  ~MeshCache();
  MeshCache(const MeshCache&) = delete;
  MeshCache& operator=(const MeshCache&) = delete;

  // True if Get(id) can succeed without an upload (the bytes or the prepared mesh are here).
  bool Contains(const std::string& id) const;

  // Stores verified upload bytes and returns the prepared mesh (building it unless it is
  // cached already). Errors: the builder's (nothing is stored then).
  absl::StatusOr<PreparedHandle> Insert(const std::string& id, std::string draco_bytes,
                                        const PrepareControl& control = {});

  // The prepared mesh of `id`, rebuilt from its cached upload if it was evicted.
  // Errors: NotFound("mesh <id> is not cached") if neither is here; the builder's.
  absl::StatusOr<PreparedHandle> Get(const std::string& id, const PrepareControl& control = {});

  // Without blocking: the prepared mesh of `id` if it is cached now (counted as a hit).
  // Errors: NotFound("mesh <id> is not cached") if neither it nor its upload is here (a
  // miss); Unavailable if it must be built first (only its upload is cached, or a build is
  // running): Get on a preparation thread does that.
  absl::StatusOr<PreparedHandle> Peek(const std::string& id);

  // Drops every entry that is not pinned (operators, tests).
  void Clear();

  MeshCacheStats stats() const;

 private:
  struct State;
  std::shared_ptr<State> state_;
};

}  // namespace rigless::server
