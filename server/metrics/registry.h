// A small Prometheus client: metric families owned by a Registry, serialised in the
// Prometheus text exposition format 0.0.4
// (https://prometheus.io/docs/instrumenting/exposition_formats/).
//
// prometheus-cpp is not packaged in Debian 12; this replaces the part of it the server
// needs (counters, gauges, histograms, scrape-time gauges) with the same data model.
//
//   Registry registry;
//   Family<Counter>& requests = registry.AddCounter(
//       "rigless_requests_total", "RPCs by method and status code.", {"method", "code"});
//   Counter& transfer_ok = requests.WithLabels({"Transfer", "OK"});  // cache this
//   transfer_ok.Increment();
//
//   Family<Histogram>& latency = registry.AddHistogram(
//       "rigless_stage_seconds", "Per-stage latency.", {"stage"}, DefaultLatencyBuckets());
//   latency.WithLabels({"infer"}).Observe(0.012);
//
//   registry.AddCallbackGauge("rigless_cache_bytes", "Bytes held by the mesh cache.", {"kind"},
//                             [&cache] {
//                               return std::vector<CallbackSample>{
//                                   {{"raw"}, static_cast<double>(cache.raw_bytes())},
//                                   {{"prepared"}, static_cast<double>(cache.prepared_bytes())}};
//                             });
//   std::string text = registry.Serialize();  // what GET /metrics answers
//
// Errors: every mistake this file can detect is a programming error in the server's own
// metric definitions (bad or duplicate names, a counter not ending in "_total", label
// values of the wrong arity, unsorted buckets), so it is reported by printing the reason to
// stderr and calling std::abort(), the way a failed CHECK would. It happens at start-up (or
// at the first WithLabels / scrape of a bad call site), never because of input from a
// client. IsValidMetricName / IsValidLabelName let code that builds names from
// configuration check them first.
//
// Thread-safety: everything here is safe to call from any number of threads at once.
// Counter, Gauge and Histogram updates are lock-free atomics; WithLabels takes a per-family
// mutex (look a child up once and keep the reference on hot paths); Serialize takes the
// registry and family mutexes only long enough to read the values.
#pragma once

#include <atomic>
#include <cstdint>
#include <functional>
#include <map>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <string_view>
#include <type_traits>
#include <utility>
#include <vector>

namespace rigless::metrics {

// Label values of one child (time series), in the order of its family's label names.
using LabelValues = std::vector<std::string>;

// True if `name` is a valid Prometheus metric name: [a-zA-Z_:][a-zA-Z0-9_:]*.
bool IsValidMetricName(std::string_view name);
// True if `name` is a valid label name: [a-zA-Z_][a-zA-Z0-9_]* and not starting with "__"
// (reserved for Prometheus' internal labels).
bool IsValidLabelName(std::string_view name);

// Upper bounds, in seconds, for request and stage latencies: 0.5 ms to 10 s in a
// 1-2.5-5 progression (14 bounds; +Inf is implicit).
std::vector<double> DefaultLatencyBuckets();

// A monotonically increasing value (requests, frames, bytes). Owned by its Family; obtain
// one with Family<Counter>::WithLabels.
class Counter {
 public:
  Counter(const Counter&) = delete;
  Counter& operator=(const Counter&) = delete;

  // Adds `amount`. A negative or NaN amount is ignored (a counter must never go down,
  // and one bad call site must not poison the series); +Inf is added as is.
  void Increment(double amount = 1.0);
  double value() const { return value_.load(std::memory_order_relaxed); }

 private:
  template <typename>
  friend class Family;
  Counter() = default;

  std::atomic<double> value_{0.0};
};

// A value that can go up and down (in-flight streams, queue depth). Starts at 0.
class Gauge {
 public:
  Gauge(const Gauge&) = delete;
  Gauge& operator=(const Gauge&) = delete;

  void Set(double value) { value_.store(value, std::memory_order_relaxed); }
  void Increment(double amount = 1.0);
  void Decrement(double amount = 1.0) { Increment(-amount); }
  double value() const { return value_.load(std::memory_order_relaxed); }

 private:
  template <typename>
  friend class Family;
  Gauge() = default;

  std::atomic<double> value_{0.0};
};

// Counts observations (latencies, sizes) into buckets with fixed upper bounds.
class Histogram {
 public:
  // A consistent-enough copy of the state: `cumulative_counts[i]` is the number of
  // observations <= bounds[i], and cumulative_counts.back() (the +Inf bucket) == count.
  // `sum` is read separately from the buckets, so under concurrent Observe calls it may
  // include a few observations that the counts do not yet (as in every Prometheus client).
  struct Snapshot {
    std::vector<double> bounds;               // strictly increasing, finite
    std::vector<uint64_t> cumulative_counts;  // bounds.size() + 1 entries
    double sum = 0.0;
    uint64_t count = 0;
  };

  Histogram(const Histogram&) = delete;
  Histogram& operator=(const Histogram&) = delete;

  // Records `value` in the first bucket whose upper bound is >= value (Prometheus' "le"),
  // or in +Inf. NaN goes to +Inf and makes the sum NaN, as in the reference clients.
  void Observe(double value);
  Snapshot snapshot() const;

 private:
  template <typename>
  friend class Family;
  explicit Histogram(const std::vector<double>& bounds);

  const std::vector<double> bounds_;
  // Non-cumulative per-bucket counts; the last one is +Inf. unique_ptr<[]> because
  // atomics cannot live in a resizable vector.
  std::unique_ptr<std::atomic<uint64_t>[]> counts_;
  std::atomic<double> sum_{0.0};
};

namespace internal {

enum class MetricType { kCounter, kGauge, kHistogram };

// What the Registry keeps of a family: its metadata and how to print its samples.
class FamilyBase {
 public:
  FamilyBase(std::string name, std::string help, std::vector<std::string> label_names,
             MetricType type);
  virtual ~FamilyBase() = default;
  FamilyBase(const FamilyBase&) = delete;
  FamilyBase& operator=(const FamilyBase&) = delete;

  const std::string& name() const { return name_; }
  const std::string& help() const { return help_; }
  const std::vector<std::string>& label_names() const { return label_names_; }
  MetricType type() const { return type_; }

  // Appends the family's sample lines (not its # HELP / # TYPE lines) to `out`.
  virtual void AppendSamples(std::string* out) const = 0;

 protected:
  // Aborts unless `label_values` has one value per label name.
  void CheckArity(const LabelValues& label_values) const;

 private:
  const std::string name_;
  const std::string help_;
  const std::vector<std::string> label_names_;
  const MetricType type_;
};

// Sample-line writers for Family<Metric>::AppendSamples (defined in registry.cc).
void AppendMetric(const FamilyBase& family, const LabelValues& values, const Counter& metric,
                  std::string* out);
void AppendMetric(const FamilyBase& family, const LabelValues& values, const Gauge& metric,
                  std::string* out);
void AppendMetric(const FamilyBase& family, const LabelValues& values, const Histogram& metric,
                  std::string* out);

}  // namespace internal

// Formats `value` as the Prometheus Go client does (strconv 'g' with shortest round-trip
// digits: "0.0005", "12.5", "1.234567e+06", "1e-05"), with "+Inf", "-Inf" and "NaN". The
// text parses back to exactly `value`. Exposed for tests and for code that writes "le".
std::string FormatValue(double value);

// All children of one metric: one per distinct set of label values. Owned by the Registry;
// references to it and to its children stay valid for the Registry's lifetime.
// Metric is Counter, Gauge or Histogram.
template <typename Metric>
class Family final : public internal::FamilyBase {
 public:
  // Returns the child for `label_values` (one per label name, in order; any UTF-8 text),
  // creating it at zero on first use. Takes the family's mutex and allocates the key, so
  // call it once per call site and keep the reference rather than per event. A family
  // without labels already holds its only child, WithLabels({}), so it is exported as 0
  // before the first event. Aborts on the wrong number of values.
  Metric& WithLabels(const LabelValues& label_values) {
    CheckArity(label_values);
    std::lock_guard<std::mutex> lock(mutex_);
    std::unique_ptr<Metric>& child = children_[label_values];
    if (child == nullptr) child.reset(NewChild());
    return *child;
  }

  void AppendSamples(std::string* out) const override {
    std::lock_guard<std::mutex> lock(mutex_);
    for (const auto& [values, child] : children_) {
      internal::AppendMetric(*this, values, *child, out);
    }
  }

 private:
  friend class Registry;

  Family(std::string name, std::string help, std::vector<std::string> label_names,
         internal::MetricType type, std::vector<double> bucket_bounds = {})
      : FamilyBase(std::move(name), std::move(help), std::move(label_names), type),
        bucket_bounds_(std::move(bucket_bounds)) {
    if (FamilyBase::label_names().empty()) WithLabels({});
  }

  Metric* NewChild() const {
    if constexpr (std::is_same_v<Metric, Histogram>) {
      return new Histogram(bucket_bounds_);
    } else {
      return new Metric();
    }
  }

  const std::vector<double> bucket_bounds_;  // histograms only
  mutable std::mutex mutex_;
  // Ordered so that Serialize is deterministic (sorted by label values); unique_ptr so that
  // children never move when the map grows.
  std::map<LabelValues, std::unique_ptr<Metric>> children_;
};

// One sample produced by a collect callback: label values (one per label name) and value.
using CallbackSample = std::pair<LabelValues, double>;
using CollectCallback = std::function<std::vector<CallbackSample>()>;

// Owns metric families and serialises them. Neither copyable nor movable, because callers
// hold references into it. Thread-safe (see the top of this file).
class Registry {
 public:
  Registry() = default;
  Registry(const Registry&) = delete;
  Registry& operator=(const Registry&) = delete;
  ~Registry();

  // Each Add* registers a new family and returns it; the reference is valid for the
  // Registry's lifetime. `help` is free text (escaped on output). `label_names` must be
  // valid label names (IsValidLabelName), distinct, and for histograms not "le".
  // Aborts on an invalid name, on a name already registered, or on a name that collides
  // with a histogram's _bucket / _sum / _count series.

  // `name` must end in "_total", the Prometheus convention for counters.
  Family<Counter>& AddCounter(const std::string& name, const std::string& help,
                              const std::vector<std::string>& label_names);
  Family<Gauge>& AddGauge(const std::string& name, const std::string& help,
                          const std::vector<std::string>& label_names);
  // `bucket_bounds`: finite upper bounds, strictly increasing; a trailing +Inf may be given
  // and is dropped (the +Inf bucket is always there). May be empty (only +Inf).
  Family<Histogram>& AddHistogram(const std::string& name, const std::string& help,
                                  const std::vector<std::string>& label_names,
                                  std::vector<double> bucket_bounds);

  // A gauge (or counter) family whose samples `collect` computes at every Serialize, for
  // values that live elsewhere (cache bytes, a cache's own hit counter). `collect` is
  // called from the thread that serialises, with no registry lock held; it must be
  // thread-safe, must not throw, and must stay callable for the Registry's lifetime.
  // Samples are printed sorted by label values; of duplicate label sets only the first is
  // kept (Prometheus rejects a scrape that repeats a series). A sample with the wrong
  // number of label values aborts. A callback counter's name must end in "_total".
  void AddCallbackGauge(const std::string& name, const std::string& help,
                        const std::vector<std::string>& label_names, CollectCallback collect);
  void AddCallbackCounter(const std::string& name, const std::string& help,
                          const std::vector<std::string>& label_names, CollectCallback collect);

  // The text exposition format 0.0.4: for every family, sorted by name, a "# HELP" line
  // (left out when `help` is empty), a "# TYPE" line, then one line per sample, children
  // sorted by label values and histogram buckets in increasing "le" with "+Inf" last,
  // then _sum and _count. Every line ends in '\n'; no timestamps. A family with no
  // children yet is printed with its HELP and TYPE lines only.
  std::string Serialize() const;

 private:
  // Validates, checks collisions and takes ownership; returns the stored family.
  internal::FamilyBase& Register(std::unique_ptr<internal::FamilyBase> family);

  mutable std::mutex mutex_;
  std::map<std::string, std::unique_ptr<internal::FamilyBase>> families_;  // by name
  // Every series name in use: family names plus histograms' _bucket/_sum/_count.
  std::set<std::string> series_names_;
};

}  // namespace rigless::metrics
