#include "server/metrics/registry.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <iterator>
#include <system_error>

namespace rigless::metrics {
namespace {

using internal::FamilyBase;
using internal::MetricType;

[[noreturn]] void Die(const std::string& message) {
  std::fprintf(stderr, "rigless::metrics: %s\n", message.c_str());
  std::fflush(stderr);
  std::abort();
}

bool IsAsciiLetter(char c) { return (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z'); }
bool IsAsciiDigit(char c) { return c >= '0' && c <= '9'; }

// The HELP text escapes only backslash and newline; label values also escape '"'
// (exposition format 0.0.4).
void AppendEscaped(std::string_view text, bool escape_quote, std::string* out) {
  for (char c : text) {
    switch (c) {
      case '\\':
        out->append("\\\\");
        break;
      case '\n':
        out->append("\\n");
        break;
      case '"':
        if (escape_quote) {
          out->append("\\\"");
        } else {
          out->push_back(c);
        }
        break;
      default:
        out->push_back(c);
    }
  }
}

// One sample line: name{label="value",...,le="..."} value. `le` is null except for
// histogram buckets, where it goes last as in the reference clients.
void AppendSampleLine(std::string_view name, const std::vector<std::string>& label_names,
                      const LabelValues& label_values, const std::string* le,
                      std::string_view value, std::string* out) {
  out->append(name);
  if (!label_names.empty() || le != nullptr) {
    out->push_back('{');
    for (size_t i = 0; i < label_names.size(); ++i) {
      if (i > 0) out->push_back(',');
      out->append(label_names[i]);
      out->append("=\"");
      AppendEscaped(label_values[i], /*escape_quote=*/true, out);
      out->push_back('"');
    }
    if (le != nullptr) {
      if (!label_names.empty()) out->push_back(',');
      out->append("le=\"");
      out->append(*le);
      out->push_back('"');
    }
    out->push_back('}');
  }
  out->push_back(' ');
  out->append(value);
  out->push_back('\n');
}

const char* TypeName(MetricType type) {
  switch (type) {
    case MetricType::kCounter:
      return "counter";
    case MetricType::kGauge:
      return "gauge";
    case MetricType::kHistogram:
      return "histogram";
  }
  return "untyped";
}

// A family whose samples are computed at scrape time.
class CallbackFamily final : public FamilyBase {
 public:
  CallbackFamily(std::string name, std::string help, std::vector<std::string> label_names,
                 MetricType type, CollectCallback collect)
      : FamilyBase(std::move(name), std::move(help), std::move(label_names), type),
        collect_(std::move(collect)) {}

  void AppendSamples(std::string* out) const override {
    std::vector<CallbackSample> samples = collect_();
    for (const CallbackSample& sample : samples) CheckArity(sample.first);
    // Stable, so that "the first of duplicates wins" means first as returned.
    std::stable_sort(
        samples.begin(), samples.end(),
        [](const CallbackSample& a, const CallbackSample& b) { return a.first < b.first; });
    const LabelValues* previous = nullptr;
    for (const CallbackSample& sample : samples) {
      if (previous != nullptr && *previous == sample.first) continue;
      previous = &sample.first;
      AppendSampleLine(name(), label_names(), sample.first, nullptr, FormatValue(sample.second),
                       out);
    }
  }

 private:
  const CollectCallback collect_;
};

}  // namespace

bool IsValidMetricName(std::string_view name) {
  if (name.empty()) return false;
  for (size_t i = 0; i < name.size(); ++i) {
    const char c = name[i];
    const bool ok = IsAsciiLetter(c) || c == '_' || c == ':' || (i > 0 && IsAsciiDigit(c));
    if (!ok) return false;
  }
  return true;
}

bool IsValidLabelName(std::string_view name) {
  if (name.empty() || name.substr(0, 2) == "__") return false;
  for (size_t i = 0; i < name.size(); ++i) {
    const char c = name[i];
    const bool ok = IsAsciiLetter(c) || c == '_' || (i > 0 && IsAsciiDigit(c));
    if (!ok) return false;
  }
  return true;
}

std::vector<double> DefaultLatencyBuckets() {
  return {0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10};
}

std::string FormatValue(double value) {
  if (std::isnan(value)) return "NaN";
  if (std::isinf(value)) return value > 0 ? "+Inf" : "-Inf";
  // -0 prints as "0", as the Go client does (it compares with == 0).
  if (value == 0) return "0";
  // Shortest round-trip digits in scientific form, "-d.ddde±XX", then Go's %g layout:
  // scientific if the decimal exponent is < -4 or >= 6 (Go's fixed choice for shortest
  // precision), fixed otherwise.
  char buffer[64];
  const std::to_chars_result result =
      std::to_chars(buffer, buffer + sizeof(buffer), value, std::chars_format::scientific);
  if (result.ec != std::errc()) return "NaN";  // unreachable: 64 bytes hold any double
  const std::string_view scientific(buffer, result.ptr - buffer);
  const size_t e = scientific.find('e');
  int exponent = 0;
  std::from_chars(scientific.data() + e + (scientific[e + 1] == '+' ? 2 : 1),
                  scientific.data() + scientific.size(), exponent);
  if (exponent < -4 || exponent >= 6) return std::string(scientific);

  const bool negative = value < 0;
  std::string digits;
  for (char c : scientific.substr(negative ? 1 : 0, e - (negative ? 1 : 0))) {
    if (c != '.') digits.push_back(c);
  }
  const int point = exponent + 1;  // digits before the decimal point; may be <= 0
  std::string out = negative ? "-" : "";
  if (point <= 0) {
    out.append("0.");
    out.append(static_cast<size_t>(-point), '0');
    out.append(digits);
  } else if (static_cast<size_t>(point) >= digits.size()) {
    out.append(digits);
    out.append(static_cast<size_t>(point) - digits.size(), '0');
  } else {
    out.append(digits, 0, point);
    out.push_back('.');
    out.append(digits, point, std::string::npos);
  }
  return out;
}

void Counter::Increment(double amount) {
  if (!(amount >= 0)) return;  // also rejects NaN
  value_.fetch_add(amount, std::memory_order_relaxed);
}

void Gauge::Increment(double amount) { value_.fetch_add(amount, std::memory_order_relaxed); }

Histogram::Histogram(const std::vector<double>& bounds)
    : bounds_(bounds), counts_(std::make_unique<std::atomic<uint64_t>[]>(bounds.size() + 1)) {}

void Histogram::Observe(double value) {
  const size_t bucket =
      std::isnan(value)
          ? bounds_.size()
          : static_cast<size_t>(std::lower_bound(bounds_.begin(), bounds_.end(), value) -
                                bounds_.begin());
  counts_[bucket].fetch_add(1, std::memory_order_relaxed);
  sum_.fetch_add(value, std::memory_order_relaxed);
}

Histogram::Snapshot Histogram::snapshot() const {
  Snapshot snapshot;
  snapshot.bounds = bounds_;
  snapshot.cumulative_counts.resize(bounds_.size() + 1);
  uint64_t total = 0;
  for (size_t i = 0; i <= bounds_.size(); ++i) {
    total += counts_[i].load(std::memory_order_relaxed);
    snapshot.cumulative_counts[i] = total;
  }
  snapshot.count = total;
  snapshot.sum = sum_.load(std::memory_order_relaxed);
  return snapshot;
}

namespace internal {

FamilyBase::FamilyBase(std::string name, std::string help, std::vector<std::string> label_names,
                       MetricType type)
    : name_(std::move(name)),
      help_(std::move(help)),
      label_names_(std::move(label_names)),
      type_(type) {}

void FamilyBase::CheckArity(const LabelValues& label_values) const {
  if (label_values.size() == label_names_.size()) return;
  Die("metric '" + name_ + "' has " + std::to_string(label_names_.size()) +
      " label name(s) but was given " + std::to_string(label_values.size()) + " label value(s)");
}

void AppendMetric(const FamilyBase& family, const LabelValues& values, const Counter& metric,
                  std::string* out) {
  AppendSampleLine(family.name(), family.label_names(), values, nullptr,
                   FormatValue(metric.value()), out);
}

void AppendMetric(const FamilyBase& family, const LabelValues& values, const Gauge& metric,
                  std::string* out) {
  AppendSampleLine(family.name(), family.label_names(), values, nullptr,
                   FormatValue(metric.value()), out);
}

void AppendMetric(const FamilyBase& family, const LabelValues& values, const Histogram& metric,
                  std::string* out) {
  const Histogram::Snapshot snapshot = metric.snapshot();
  const std::string bucket_name = family.name() + "_bucket";
  for (size_t i = 0; i <= snapshot.bounds.size(); ++i) {
    const std::string le = i < snapshot.bounds.size() ? FormatValue(snapshot.bounds[i]) : "+Inf";
    // Counts are integers: printed exactly rather than through a double.
    AppendSampleLine(bucket_name, family.label_names(), values, &le,
                     std::to_string(snapshot.cumulative_counts[i]), out);
  }
  AppendSampleLine(family.name() + "_sum", family.label_names(), values, nullptr,
                   FormatValue(snapshot.sum), out);
  AppendSampleLine(family.name() + "_count", family.label_names(), values, nullptr,
                   std::to_string(snapshot.count), out);
}

}  // namespace internal

Registry::~Registry() = default;

Family<Counter>& Registry::AddCounter(const std::string& name, const std::string& help,
                                      const std::vector<std::string>& label_names) {
  return static_cast<Family<Counter>&>(Register(std::unique_ptr<FamilyBase>(
      new Family<Counter>(name, help, label_names, MetricType::kCounter))));
}

Family<Gauge>& Registry::AddGauge(const std::string& name, const std::string& help,
                                  const std::vector<std::string>& label_names) {
  return static_cast<Family<Gauge>&>(Register(
      std::unique_ptr<FamilyBase>(new Family<Gauge>(name, help, label_names, MetricType::kGauge))));
}

Family<Histogram>& Registry::AddHistogram(const std::string& name, const std::string& help,
                                          const std::vector<std::string>& label_names,
                                          std::vector<double> bucket_bounds) {
  if (!bucket_bounds.empty() && std::isinf(bucket_bounds.back()) && bucket_bounds.back() > 0) {
    bucket_bounds.pop_back();
  }
  for (size_t i = 0; i < bucket_bounds.size(); ++i) {
    if (!std::isfinite(bucket_bounds[i])) {
      Die("histogram '" + name + "' has a non-finite bucket bound other than a trailing +Inf");
    }
    if (i > 0 && !(bucket_bounds[i - 1] < bucket_bounds[i])) {
      Die("histogram '" + name + "' bucket bounds are not strictly increasing at " +
          FormatValue(bucket_bounds[i]));
    }
  }
  return static_cast<Family<Histogram>&>(Register(std::unique_ptr<FamilyBase>(new Family<Histogram>(
      name, help, label_names, MetricType::kHistogram, std::move(bucket_bounds)))));
}

void Registry::AddCallbackGauge(const std::string& name, const std::string& help,
                                const std::vector<std::string>& label_names,
                                CollectCallback collect) {
  Register(std::make_unique<CallbackFamily>(name, help, label_names, MetricType::kGauge,
                                            std::move(collect)));
}

void Registry::AddCallbackCounter(const std::string& name, const std::string& help,
                                  const std::vector<std::string>& label_names,
                                  CollectCallback collect) {
  Register(std::make_unique<CallbackFamily>(name, help, label_names, MetricType::kCounter,
                                            std::move(collect)));
}

FamilyBase& Registry::Register(std::unique_ptr<FamilyBase> family) {
  const std::string& name = family->name();
  if (!IsValidMetricName(name)) {
    Die("invalid metric name '" + name + "' (must match [a-zA-Z_:][a-zA-Z0-9_:]*)");
  }
  constexpr std::string_view kTotal = "_total";
  if (family->type() == MetricType::kCounter &&
      (name.size() < kTotal.size() || name.compare(name.size() - kTotal.size(), kTotal.size(),
                                                   kTotal.data(), kTotal.size()) != 0)) {
    Die("counter name '" + name + "' must end in _total");
  }
  const std::vector<std::string>& label_names = family->label_names();
  for (size_t i = 0; i < label_names.size(); ++i) {
    if (!IsValidLabelName(label_names[i])) {
      Die("metric '" + name + "' has an invalid label name '" + label_names[i] +
          "' (must match [a-zA-Z_][a-zA-Z0-9_]* and not start with __)");
    }
    if (family->type() == MetricType::kHistogram && label_names[i] == "le") {
      Die("histogram '" + name + "' may not have a label named 'le' (it names the bucket)");
    }
    if (std::find(label_names.begin(), label_names.begin() + i, label_names[i]) !=
        label_names.begin() + i) {
      Die("metric '" + name + "' repeats the label name '" + label_names[i] + "'");
    }
  }

  std::vector<std::string> series = {name};
  if (family->type() == MetricType::kHistogram) {
    series.insert(series.end(), {name + "_bucket", name + "_sum", name + "_count"});
  }
  std::lock_guard<std::mutex> lock(mutex_);
  for (const std::string& s : series) {
    if (series_names_.count(s) > 0) {
      Die("metric '" + name + "' collides with the already registered series '" + s + "'");
    }
  }
  series_names_.insert(series.begin(), series.end());
  FamilyBase& stored = *family;
  families_.emplace(name, std::move(family));
  return stored;
}

std::string Registry::Serialize() const {
  std::vector<const FamilyBase*> families;
  {
    // Families are never removed, so the pointers outlive the lock; collect callbacks then
    // run without it (they may take their own locks, e.g. a cache's).
    std::lock_guard<std::mutex> lock(mutex_);
    families.reserve(families_.size());
    for (const auto& [name, family] : families_) families.push_back(family.get());
  }
  std::string out;
  for (const FamilyBase* family : families) {
    if (!family->help().empty()) {
      out.append("# HELP ").append(family->name()).push_back(' ');
      AppendEscaped(family->help(), /*escape_quote=*/false, &out);
      out.push_back('\n');
    }
    out.append("# TYPE ").append(family->name()).push_back(' ');
    out.append(TypeName(family->type())).push_back('\n');
    family->AppendSamples(&out);
  }
  return out;
}

}  // namespace rigless::metrics
