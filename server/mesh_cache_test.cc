#include "server/mesh_cache.h"

#include <gtest/gtest.h>

#include <atomic>
#include <chrono>
#include <thread>
#include <vector>

#include "absl/strings/str_cat.h"

namespace rigless::server {
namespace {

// A builder that makes a PreparedMesh whose size is set by the upload's length, so the
// tests control ByteSize() without running the network.
struct FakeBuilder {
  std::atomic<int> calls{0};
  int delay_ms = 0;
  MeshCache::Builder Make() {
    return [this](const std::string& id, const std::string& bytes, const PrepareControl& control)
               -> absl::StatusOr<std::shared_ptr<const PreparedMesh>> {
      ++calls;
      if (delay_ms > 0) std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms));
      if (absl::Status s = control.Check(); !s.ok()) return s;
      if (bytes == "bad") return absl::InvalidArgumentError("mesh " + id + " is invalid");
      auto mesh = std::make_shared<PreparedMesh>();
      mesh->name = id;
      mesh->mesh.vertices.resize(static_cast<Eigen::Index>(bytes.size()), 3);
      return mesh;
    };
  }
};

std::string Bytes(size_t n) { return std::string(n, 'x'); }

TEST(MeshCacheTest, InsertThenGetHits) {
  FakeBuilder builder;
  MeshCache cache({}, builder.Make());
  EXPECT_FALSE(cache.Contains("a"));
  ASSERT_TRUE(cache.Insert("a", Bytes(10)).ok());
  EXPECT_TRUE(cache.Contains("a"));
  absl::StatusOr<PreparedHandle> got = cache.Get("a");
  ASSERT_TRUE(got.ok());
  EXPECT_EQ((*got)->name, "a");
  EXPECT_EQ(cache.stats().hits, 1u);
  EXPECT_EQ(builder.calls.load(), 1);
}

TEST(MeshCacheTest, UnknownIdIsNotFound) {
  FakeBuilder builder;
  MeshCache cache({}, builder.Make());
  absl::StatusOr<PreparedHandle> got = cache.Get("nope");
  ASSERT_FALSE(got.ok());
  EXPECT_TRUE(absl::IsNotFound(got.status()));
  EXPECT_NE(got.status().message().find("nope"), std::string::npos);
}

TEST(MeshCacheTest, BuildErrorsStoreNothing) {
  FakeBuilder builder;
  MeshCache cache({}, builder.Make());
  EXPECT_FALSE(cache.Insert("a", "bad").ok());
  EXPECT_FALSE(cache.Contains("a"));
}

TEST(MeshCacheTest, EvictsLeastRecentlyUsedButRebuildsFromTheUpload) {
  FakeBuilder builder;
  const size_t one = [&] {
    MeshCache probe({}, builder.Make());
    return (*probe.Insert("p", Bytes(1000)))->ByteSize();
  }();
  MeshCacheOptions options;
  options.prepared_budget_bytes = 2 * one + one / 2;  // room for two prepared meshes
  MeshCache cache(options, builder.Make());
  ASSERT_TRUE(cache.Insert("a", Bytes(1000)).ok());
  ASSERT_TRUE(cache.Insert("b", Bytes(1000)).ok());
  ASSERT_TRUE(cache.Get("a").ok());  // a is now more recent than b
  ASSERT_TRUE(cache.Insert("c", Bytes(1000)).ok());
  const MeshCacheStats s = cache.stats();
  EXPECT_EQ(s.prepared_entries, 2u);
  EXPECT_GE(s.evictions, 1u);
  EXPECT_LE(s.prepared_bytes, options.prepared_budget_bytes);
  // b lost its prepared form but keeps its upload: Get rebuilds it (a miss, not an error).
  EXPECT_TRUE(cache.Contains("b"));
  const int before = builder.calls.load();
  ASSERT_TRUE(cache.Get("b").ok());
  EXPECT_EQ(builder.calls.load(), before + 1);
  EXPECT_GE(cache.stats().misses, 1u);
}

TEST(MeshCacheTest, NeverEvictsPinnedEntries) {
  FakeBuilder builder;
  MeshCacheOptions options;
  options.prepared_budget_bytes = 1;  // everything is over budget
  options.upload_budget_bytes = 1;
  MeshCache cache(options, builder.Make());
  absl::StatusOr<PreparedHandle> a = cache.Insert("a", Bytes(100));
  absl::StatusOr<PreparedHandle> b = cache.Insert("b", Bytes(100));
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_EQ(cache.stats().prepared_entries, 2u);  // both in use: kept over budget
  EXPECT_EQ(cache.stats().pinned_entries, 2u);
  cache.Clear();
  EXPECT_EQ(cache.stats().prepared_entries, 2u);  // Clear also spares pinned entries
  a->reset();
  EXPECT_EQ(cache.stats().prepared_entries, 1u);  // unpinned and over budget: evicted
  EXPECT_EQ((*b)->name, "b");
}

// Under pressure (a budget of two meshes, forty inserted by four threads) the least
// recently used entry is pinned the whole time: eviction passes it over and takes unpinned
// ones, the pinned handle stays valid and Get returns that same object without a rebuild.
TEST(MeshCacheTest, EvictionUnderPressureNeverEvictsAPinnedEntry) {
  FakeBuilder builder;
  const size_t one = [&] {
    MeshCache probe({}, builder.Make());
    return (*probe.Insert("p", Bytes(1000)))->ByteSize();
  }();
  MeshCacheOptions options;
  options.prepared_budget_bytes = 2 * one + one / 2;
  options.upload_budget_bytes = 3000;
  MeshCache cache(options, builder.Make());
  absl::StatusOr<PreparedHandle> pinned = cache.Insert("pinned", Bytes(1000));
  ASSERT_TRUE(pinned.ok());
  const PreparedMesh* address = pinned->get();
  const int builds_of_pinned = builder.calls.load();
  std::vector<std::thread> threads;
  std::atomic<int> failures{0};
  for (int t = 0; t < 4; ++t) {
    threads.emplace_back([&, t] {
      for (int i = 0; i < 10; ++i) {
        const std::string id = absl::StrCat("m", t, "_", i);
        absl::StatusOr<PreparedHandle> h = cache.Insert(id, Bytes(1000));
        if (!h.ok()) ++failures;
      }
    });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(failures.load(), 0);
  const MeshCacheStats s = cache.stats();
  EXPECT_GE(s.evictions, 38u) << "forty inserts into room for two must evict";
  EXPECT_EQ(s.pinned_entries, 1u);
  EXPECT_LE(s.prepared_entries, 3u);
  EXPECT_EQ((*pinned)->name, "pinned");
  absl::StatusOr<PreparedHandle> again = cache.Get("pinned");
  ASSERT_TRUE(again.ok());
  EXPECT_EQ(again->get(), address) << "the pinned entry was evicted and rebuilt";
  EXPECT_EQ(builder.calls.load(), builds_of_pinned + 40);
}

TEST(MeshCacheTest, ConcurrentMissesBuildOnce) {
  FakeBuilder builder;
  builder.delay_ms = 100;
  MeshCacheOptions options;
  options.prepared_budget_bytes = 1;  // a is evicted at once after the insert
  MeshCache cache(options, builder.Make());
  ASSERT_TRUE(cache.Insert("a", Bytes(10)).ok());
  ASSERT_EQ(cache.stats().prepared_entries, 0u);
  const int before = builder.calls.load();
  std::vector<std::thread> threads;
  std::vector<PreparedHandle> handles(8);
  for (int i = 0; i < 8; ++i) {
    threads.emplace_back([&, i] { handles[i] = *cache.Get("a"); });
  }
  for (std::thread& t : threads) t.join();
  EXPECT_EQ(builder.calls.load(), before + 1);
  for (const PreparedHandle& h : handles) EXPECT_EQ(h.get(), handles[0].get());
}

TEST(MeshCacheTest, PeekNeverBuilds) {
  FakeBuilder builder;
  MeshCacheOptions options;
  options.prepared_budget_bytes = 1;  // a's prepared form is evicted at once
  MeshCache cache(options, builder.Make());
  EXPECT_TRUE(absl::IsNotFound(cache.Peek("a").status()));
  ASSERT_TRUE(cache.Insert("a", Bytes(10)).ok());
  const int builds = builder.calls.load();
  // Only the upload is here: Peek says a build is needed and does not run it.
  EXPECT_TRUE(absl::IsUnavailable(cache.Peek("a").status()));
  EXPECT_EQ(builder.calls.load(), builds);
  absl::StatusOr<PreparedHandle> built = cache.Get("a");
  ASSERT_TRUE(built.ok());
  absl::StatusOr<PreparedHandle> peeked = cache.Peek("a");  // pinned by `built`: still here
  ASSERT_TRUE(peeked.ok()) << peeked.status();
  EXPECT_EQ(peeked->get(), built->get());
  EXPECT_EQ(builder.calls.load(), builds + 1);
}

// A build its own caller stopped (its PrepareControl said CANCELLED) is not the verdict on
// the mesh for the others waiting for it: they build it themselves.
TEST(MeshCacheTest, ACancelledBuildDoesNotFailTheOthersWaitingForIt) {
  FakeBuilder builder;
  builder.delay_ms = 200;
  MeshCacheOptions options;
  options.prepared_budget_bytes = 1;
  MeshCache cache(options, builder.Make());
  ASSERT_TRUE(cache.Insert("a", Bytes(10)).ok());
  std::atomic<bool> stop{false};
  const PrepareControl stopping{[&stop]() -> absl::Status {
    return stop.load() ? absl::CancelledError("caller gone") : absl::OkStatus();
  }};
  absl::Status first;
  std::thread leaver([&] { first = cache.Get("a", stopping).status(); });
  std::this_thread::sleep_for(std::chrono::milliseconds(50));  // the leaver's build runs
  absl::StatusOr<PreparedHandle> second;
  std::thread stayer([&] { second = cache.Get("a"); });
  stop.store(true);
  leaver.join();
  stayer.join();
  EXPECT_TRUE(absl::IsCancelled(first)) << first;
  ASSERT_TRUE(second.ok()) << second.status();
  EXPECT_EQ((*second)->name, "a");
}

TEST(MeshCacheTest, HandlesMayOutliveTheCache) {
  FakeBuilder builder;
  PreparedHandle handle;
  {
    MeshCache cache({}, builder.Make());
    handle = *cache.Insert("a", Bytes(5));
  }
  EXPECT_EQ(handle->name, "a");
}

}  // namespace
}  // namespace rigless::server
