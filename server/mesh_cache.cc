#include "server/mesh_cache.h"

#include <future>
#include <list>
#include <unordered_map>

#include "absl/base/thread_annotations.h"
#include "absl/strings/str_cat.h"
#include "absl/synchronization/mutex.h"

namespace rigless::server {

using BuildResult = absl::StatusOr<std::shared_ptr<const PreparedMesh>>;

namespace {

// A copy of `status` with a reference count of its own. Handing one error to callers on
// other threads as copies shares its heap representation, whose last release happens in
// Debian's abseil library, which is not built with ThreadSanitizer: TSan then reports the
// release racing the other threads' copies (docs/hardening.md). A copy per caller costs a
// message copy on an error path and keeps the service's TSan runs meaningful.
absl::Status Unshared(const absl::Status& status) {
  return status.ok() ? status : absl::Status(status.code(), status.message());
}

}  // namespace

struct MeshCache::State : std::enable_shared_from_this<MeshCache::State> {
  struct Entry {
    std::string upload;  // empty once evicted
    bool has_upload = false;
    std::shared_ptr<const PreparedMesh> prepared;
    size_t prepared_bytes = 0;
    int pins = 0;
    std::list<std::string>::iterator upload_lru;    // valid iff has_upload
    std::list<std::string>::iterator prepared_lru;  // valid iff prepared
    std::shared_future<BuildResult> building;       // valid while a build runs
  };

  MeshCacheOptions options;
  Builder builder;
  mutable absl::Mutex mutex;
  std::unordered_map<std::string, Entry> entries ABSL_GUARDED_BY(mutex);
  std::list<std::string> upload_lru ABSL_GUARDED_BY(mutex);    // front = most recently used
  std::list<std::string> prepared_lru ABSL_GUARDED_BY(mutex);  // front = most recently used
  MeshCacheStats stats ABSL_GUARDED_BY(mutex);

  void TouchPrepared(Entry& e) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex) {
    prepared_lru.splice(prepared_lru.begin(), prepared_lru, e.prepared_lru);
  }
  void TouchUpload(Entry& e) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex) {
    upload_lru.splice(upload_lru.begin(), upload_lru, e.upload_lru);
  }

  void MaybeErase(const std::string& id) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex) {
    auto it = entries.find(id);
    if (it == entries.end()) return;
    const Entry& e = it->second;
    if (!e.has_upload && e.prepared == nullptr && e.pins == 0 && !e.building.valid()) {
      entries.erase(it);
    }
  }

  void DropUpload(Entry& e) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex) {
    stats.upload_bytes -= e.upload.size();
    upload_lru.erase(e.upload_lru);
    e.upload = std::string();
    e.has_upload = false;
  }

  void DropPrepared(Entry& e) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex) {
    stats.prepared_bytes -= e.prepared_bytes;
    --stats.prepared_entries;
    prepared_lru.erase(e.prepared_lru);
    e.prepared.reset();
    e.prepared_bytes = 0;
  }

  // Evicts least recently used unpinned entries until both budgets hold (or only pinned
  // entries are left).
  void Enforce() ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex) {
    auto it = prepared_lru.end();
    while (stats.prepared_bytes > options.prepared_budget_bytes && it != prepared_lru.begin()) {
      auto victim = std::prev(it);
      Entry& e = entries.at(*victim);
      if (e.pins > 0) {
        it = victim;
        continue;
      }
      const std::string id = *victim;
      DropPrepared(e);  // erases `victim` only; `it` stays valid
      ++stats.evictions;
      MaybeErase(id);
    }
    while (stats.upload_bytes > options.upload_budget_bytes && !upload_lru.empty()) {
      const std::string id = upload_lru.back();
      DropUpload(entries.at(id));
      ++stats.evictions;
      MaybeErase(id);
    }
  }

  void StorePrepared(Entry& e, std::shared_ptr<const PreparedMesh> prepared, const std::string& id)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex) {
    if (e.prepared != nullptr) return;
    e.prepared = std::move(prepared);
    e.prepared_bytes = e.prepared->ByteSize();
    stats.prepared_bytes += e.prepared_bytes;
    ++stats.prepared_entries;
    prepared_lru.push_front(id);
    e.prepared_lru = prepared_lru.begin();
  }

  PreparedHandle Pin(Entry& e, const std::string& id) ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex) {
    if (e.pins++ == 0) ++stats.pinned_entries;
    std::weak_ptr<State> weak = weak_from_this();
    std::shared_ptr<const PreparedMesh> keep = e.prepared;
    const PreparedMesh* raw = keep.get();
    return PreparedHandle(raw, [weak, id, keep = std::move(keep)](const PreparedMesh*) {
      if (std::shared_ptr<State> state = weak.lock()) state->Unpin(id);
    });
  }

  void Unpin(const std::string& id) ABSL_LOCKS_EXCLUDED(mutex) {
    absl::MutexLock lock(&mutex);
    auto it = entries.find(id);
    if (it == entries.end()) return;
    if (--it->second.pins == 0) --stats.pinned_entries;
    Enforce();
    MaybeErase(id);
  }

  // Returns the pinned prepared mesh, building it from `upload` (or the cached upload)
  // once per id. `upload` non-null: an Insert.
  absl::StatusOr<PreparedHandle> Acquire(const std::string& id, std::string* upload,
                                         const PrepareControl& control) ABSL_LOCKS_EXCLUDED(mutex) {
    absl::MutexLock lock(&mutex);
    return AcquireLocked(id, upload, control);
  }

  // Acquire's work; releases the mutex while it waits for another caller's build or builds.
  absl::StatusOr<PreparedHandle> AcquireLocked(const std::string& id, std::string* upload,
                                               const PrepareControl& control)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex) {
    for (;;) {
      auto it = entries.find(id);
      if (it != entries.end() && it->second.prepared != nullptr) {
        Entry& e = it->second;
        if (upload == nullptr) ++stats.hits;
        TouchPrepared(e);
        if (upload != nullptr && !e.has_upload) StoreUpload(e, id, std::move(*upload));
        PreparedHandle handle = Pin(e, id);
        Enforce();
        return handle;
      }
      if (it != entries.end() && it->second.building.valid()) {
        std::shared_future<BuildResult> pending = it->second.building;
        mutex.Unlock();
        const BuildResult& result = pending.get();
        mutex.Lock();
        if (!result.ok()) {
          // That build's own caller stopped it: not a verdict on the mesh, so build it for
          // this caller (unless this caller is stopping too).
          const bool stopped =
              absl::IsCancelled(result.status()) || absl::IsDeadlineExceeded(result.status());
          if (!stopped) return Unshared(result.status());
          mutex.Unlock();
          absl::Status mine = control.Check();
          mutex.Lock();
          if (!mine.ok()) return mine;
        }
        continue;  // stored by the builder: pin it on the next pass (or rebuild if evicted)
      }
      if (upload == nullptr) {
        ++stats.misses;
        if (it == entries.end() || !it->second.has_upload) {
          return absl::NotFoundError(absl::StrCat("mesh ", id, " is not cached"));
        }
      }
      Entry& e = entries[id];
      std::string bytes = upload != nullptr ? *upload : e.upload;
      std::promise<BuildResult> promise;
      e.building = promise.get_future().share();
      ++stats.builds;
      mutex.Unlock();
      BuildResult built = builder(id, bytes, control);
      mutex.Lock();
      Entry& after = entries[id];
      after.building = std::shared_future<BuildResult>();
      if (built.ok()) {
        StorePrepared(after, *built, id);
        if (upload != nullptr && !after.has_upload) StoreUpload(after, id, std::move(bytes));
      }
      promise.set_value(built);
      if (!built.ok()) {
        MaybeErase(id);
        return built.status();
      }
      PreparedHandle handle = Pin(after, id);
      Enforce();
      return handle;
    }
  }

  void StoreUpload(Entry& e, const std::string& id, std::string bytes)
      ABSL_EXCLUSIVE_LOCKS_REQUIRED(mutex) {
    stats.upload_bytes += bytes.size();
    e.upload = std::move(bytes);
    e.has_upload = true;
    upload_lru.push_front(id);
    e.upload_lru = upload_lru.begin();
  }
};

MeshCache::MeshCache(const MeshCacheOptions& options, Builder builder)
    : state_(std::make_shared<State>()) {
  state_->options = options;
  state_->builder = std::move(builder);
}

MeshCache::~MeshCache() = default;

bool MeshCache::Contains(const std::string& id) const {
  absl::MutexLock lock(&state_->mutex);
  auto it = state_->entries.find(id);
  return it != state_->entries.end() &&
         (it->second.has_upload || it->second.prepared != nullptr || it->second.building.valid());
}

absl::StatusOr<PreparedHandle> MeshCache::Insert(const std::string& id, std::string draco_bytes,
                                                 const PrepareControl& control) {
  return state_->Acquire(id, &draco_bytes, control);
}

absl::StatusOr<PreparedHandle> MeshCache::Get(const std::string& id,
                                              const PrepareControl& control) {
  return state_->Acquire(id, nullptr, control);
}

absl::StatusOr<PreparedHandle> MeshCache::Peek(const std::string& id) {
  absl::MutexLock lock(&state_->mutex);
  auto it = state_->entries.find(id);
  if (it != state_->entries.end() && it->second.prepared != nullptr) {
    State::Entry& e = it->second;
    ++state_->stats.hits;
    state_->TouchPrepared(e);
    return state_->Pin(e, id);
  }
  if (it == state_->entries.end() || (!it->second.has_upload && !it->second.building.valid())) {
    ++state_->stats.misses;
    return absl::NotFoundError(absl::StrCat("mesh ", id, " is not cached"));
  }
  // Counted by the Get that builds it.
  return absl::UnavailableError(absl::StrCat("mesh ", id, " must be prepared first"));
}

void MeshCache::Clear() {
  absl::MutexLock lock(&state_->mutex);
  std::vector<std::string> ids;
  for (auto& [id, e] : state_->entries) ids.push_back(id);
  for (const std::string& id : ids) {
    State::Entry& e = state_->entries.at(id);
    if (e.pins > 0) continue;
    if (e.prepared != nullptr) state_->DropPrepared(e);
    if (e.has_upload) state_->DropUpload(e);
    state_->MaybeErase(id);
  }
}

MeshCacheStats MeshCache::stats() const {
  absl::MutexLock lock(&state_->mutex);
  return state_->stats;
}

}  // namespace rigless::server
