#include "server/metrics/registry.h"

#include <gtest/gtest.h>

#include <atomic>
#include <cfloat>
#include <cmath>
#include <cstdint>
#include <cstdlib>
#include <cstring>
#include <limits>
#include <random>
#include <string>
#include <thread>
#include <utility>
#include <vector>

namespace rigless::metrics {
namespace {

TEST(RegistryTest, SerializesTheTextFormatExactly) {
  Registry registry;
  Family<Counter>& requests = registry.AddCounter(
      "rigless_requests_total", "RPCs by method and status code.", {"method", "code"});
  requests.WithLabels({"Transfer", "OK"}).Increment(3);
  requests.WithLabels({"Prepare", "NOT_FOUND"}).Increment();

  registry.AddGauge("rigless_in_flight_streams", "Streams being served.", {})
      .WithLabels({})
      .Set(2.5);

  Family<Histogram>& stage = registry.AddHistogram("rigless_stage_seconds", "Per-stage latency.",
                                                   {"stage"}, {0.001, 0.5, 2});
  Histogram& infer = stage.WithLabels({"infer"});
  infer.Observe(0.0005);
  infer.Observe(0.001);  // on a bound: "le" means <=, so it counts in le="0.001"
  infer.Observe(1);
  infer.Observe(5);

  // HELP escapes only \ and newline; label values also escape ".
  registry.AddGauge("rigless_model_info", "Model \"info\" \\ line1\nline2", {"version"})
      .WithLabels({"a\"b\\c\nd"})
      .Set(1);

  registry.AddCallbackGauge("rigless_cache_bytes", "Bytes held by the cache.", {"kind"}, [] {
    // Unsorted, and "raw" twice: the first one returned wins.
    return std::vector<CallbackSample>{{{"raw"}, 100}, {{"prepared"}, 2048}, {{"raw"}, 7}};
  });
  registry.AddCounter("rigless_no_help_total", "", {});

  EXPECT_EQ(registry.Serialize(),
            "# HELP rigless_cache_bytes Bytes held by the cache.\n"
            "# TYPE rigless_cache_bytes gauge\n"
            "rigless_cache_bytes{kind=\"prepared\"} 2048\n"
            "rigless_cache_bytes{kind=\"raw\"} 100\n"
            "# HELP rigless_in_flight_streams Streams being served.\n"
            "# TYPE rigless_in_flight_streams gauge\n"
            "rigless_in_flight_streams 2.5\n"
            "# HELP rigless_model_info Model \"info\" \\\\ line1\\nline2\n"
            "# TYPE rigless_model_info gauge\n"
            "rigless_model_info{version=\"a\\\"b\\\\c\\nd\"} 1\n"
            "# TYPE rigless_no_help_total counter\n"
            "rigless_no_help_total 0\n"
            "# HELP rigless_requests_total RPCs by method and status code.\n"
            "# TYPE rigless_requests_total counter\n"
            "rigless_requests_total{method=\"Prepare\",code=\"NOT_FOUND\"} 1\n"
            "rigless_requests_total{method=\"Transfer\",code=\"OK\"} 3\n"
            "# HELP rigless_stage_seconds Per-stage latency.\n"
            "# TYPE rigless_stage_seconds histogram\n"
            "rigless_stage_seconds_bucket{stage=\"infer\",le=\"0.001\"} 2\n"
            "rigless_stage_seconds_bucket{stage=\"infer\",le=\"0.5\"} 2\n"
            "rigless_stage_seconds_bucket{stage=\"infer\",le=\"2\"} 3\n"
            "rigless_stage_seconds_bucket{stage=\"infer\",le=\"+Inf\"} 4\n"
            "rigless_stage_seconds_sum{stage=\"infer\"} 6.0015\n"
            "rigless_stage_seconds_count{stage=\"infer\"} 4\n");
}

TEST(RegistryTest, UnlabelledHistogramHasOnlyTheLeLabel) {
  Registry registry;
  registry.AddHistogram("queue_seconds", "h", {}, {0.25}).WithLabels({}).Observe(0.1);
  EXPECT_EQ(registry.Serialize(),
            "# HELP queue_seconds h\n"
            "# TYPE queue_seconds histogram\n"
            "queue_seconds_bucket{le=\"0.25\"} 1\n"
            "queue_seconds_bucket{le=\"+Inf\"} 1\n"
            "queue_seconds_sum 0.1\n"
            "queue_seconds_count 1\n");
}

TEST(RegistryTest, LabelledFamilyWithoutChildrenPrintsOnlyMetadata) {
  Registry registry;
  registry.AddCounter("frames_total", "Frames.", {"method"});
  EXPECT_EQ(registry.Serialize(), "# HELP frames_total Frames.\n# TYPE frames_total counter\n");
}

TEST(RegistryTest, CallbackRunsAtEveryScrape) {
  Registry registry;
  double bytes = 1;
  registry.AddCallbackGauge("cache_bytes", "b", {}, [&bytes] {
    return std::vector<CallbackSample>{{{}, bytes}};
  });
  registry.AddCallbackCounter("cache_hits_total", "c", {"kind"}, [] {
    return std::vector<CallbackSample>{{{"raw"}, 12}};
  });
  EXPECT_EQ(registry.Serialize(),
            "# HELP cache_bytes b\n# TYPE cache_bytes gauge\ncache_bytes 1\n"
            "# HELP cache_hits_total c\n# TYPE cache_hits_total counter\n"
            "cache_hits_total{kind=\"raw\"} 12\n");
  bytes = 1e9;
  EXPECT_NE(registry.Serialize().find("cache_bytes 1e+09\n"), std::string::npos);
}

TEST(FormatValueTest, MatchesThePrometheusGoClient) {
  // Expected strings are what Go's strconv.FormatFloat(v, 'g', -1, 64) prints.
  const std::vector<std::pair<double, std::string>> cases = {
      {0, "0"},
      {-0.0, "0"},
      {1, "1"},
      {-1, "-1"},
      {2.5, "2.5"},
      {0.1, "0.1"},
      {100, "100"},
      {0.0005, "0.0005"},
      {0.0001, "0.0001"},
      {0.00001, "1e-05"},
      {123456, "123456"},
      {999999, "999999"},
      {1e6, "1e+06"},
      {1234567, "1.234567e+06"},
      {12345.678, "12345.678"},
      {-0.025, "-0.025"},
      {1.0 / 3, "0.3333333333333333"},
      {1e21, "1e+21"},
      {1e100, "1e+100"},
      {5e-324, "5e-324"},
      {DBL_MAX, "1.7976931348623157e+308"},
      {std::numeric_limits<double>::infinity(), "+Inf"},
      {-std::numeric_limits<double>::infinity(), "-Inf"},
      {std::numeric_limits<double>::quiet_NaN(), "NaN"},
  };
  for (const auto& [value, text] : cases) EXPECT_EQ(FormatValue(value), text) << value;
}

TEST(FormatValueTest, RoundTrips) {
  std::mt19937_64 random(7);
  std::uniform_int_distribution<uint64_t> bits;
  int checked = 0;
  for (int i = 0; i < 100000; ++i) {
    const uint64_t b = bits(random);
    double value;
    std::memcpy(&value, &b, sizeof(value));
    if (!std::isfinite(value)) continue;
    const std::string text = FormatValue(value);
    ASSERT_EQ(std::strtod(text.c_str(), nullptr), value) << text;
    ++checked;
  }
  for (double value : DefaultLatencyBuckets()) {
    EXPECT_EQ(std::strtod(FormatValue(value).c_str(), nullptr), value);
  }
  EXPECT_GT(checked, 90000);
}

TEST(CounterTest, IncrementsAndIgnoresNegativeAmounts) {
  Registry registry;
  Counter& counter = registry.AddCounter("c_total", "", {}).WithLabels({});
  counter.Increment();
  counter.Increment(2.5);
  counter.Increment(-10);
  counter.Increment(std::numeric_limits<double>::quiet_NaN());
  EXPECT_EQ(counter.value(), 3.5);
}

TEST(GaugeTest, SetIncrementDecrement) {
  Registry registry;
  Gauge& gauge = registry.AddGauge("g", "", {}).WithLabels({});
  EXPECT_EQ(gauge.value(), 0);
  gauge.Set(10);
  gauge.Increment();
  gauge.Increment(4);
  gauge.Decrement();
  gauge.Decrement(20);
  EXPECT_EQ(gauge.value(), -6);
}

TEST(HistogramTest, CumulativeBucketsAndNaN) {
  Registry registry;
  // The trailing +Inf is accepted and is the implicit bucket.
  Histogram& histogram =
      registry.AddHistogram("h_seconds", "", {}, {1, 2, std::numeric_limits<double>::infinity()})
          .WithLabels({});
  for (double v : {-5.0, 1.0, 1.5, 2.0, 3.0}) histogram.Observe(v);
  histogram.Observe(std::numeric_limits<double>::quiet_NaN());
  const Histogram::Snapshot s = histogram.snapshot();
  EXPECT_EQ(s.bounds, (std::vector<double>{1, 2}));
  EXPECT_EQ(s.cumulative_counts, (std::vector<uint64_t>{2, 4, 6}));
  EXPECT_EQ(s.count, 6u);
  EXPECT_TRUE(std::isnan(s.sum));
}

TEST(HistogramTest, DefaultLatencyBuckets) {
  const std::vector<double> buckets = DefaultLatencyBuckets();
  ASSERT_FALSE(buckets.empty());
  EXPECT_EQ(buckets.front(), 0.0005);
  EXPECT_EQ(buckets.back(), 10);
  for (size_t i = 1; i < buckets.size(); ++i) EXPECT_LT(buckets[i - 1], buckets[i]);
}

TEST(FamilyTest, WithLabelsReturnsAStableChild) {
  Registry registry;
  Family<Counter>& family = registry.AddCounter("x_total", "", {"id"});
  Counter& first = family.WithLabels({"0"});
  for (int i = 1; i < 1000; ++i) family.WithLabels({std::to_string(i)}).Increment();
  first.Increment(7);
  EXPECT_EQ(&family.WithLabels({"0"}), &first);
  EXPECT_EQ(family.WithLabels({"0"}).value(), 7);
  EXPECT_EQ(family.WithLabels({"999"}).value(), 1);
}

TEST(RegistryTest, ConcurrentUpdatesGiveExactTotals) {
  Registry registry;
  Family<Counter>& counters = registry.AddCounter("ops_total", "", {"kind"});
  Gauge& gauge = registry.AddGauge("in_flight", "", {}).WithLabels({});
  Family<Histogram>& histograms =
      registry.AddHistogram("op_seconds", "", {"kind"}, DefaultLatencyBuckets());
  constexpr int kThreads = 8;
  constexpr int kIterations = 20000;
  std::atomic<bool> done{false};
  // Scrapes while the updates run: must neither crash nor block them.
  std::thread scraper([&] {
    while (!done.load()) registry.Serialize();
  });
  std::vector<std::thread> threads;
  for (int t = 0; t < kThreads; ++t) {
    threads.emplace_back([&, t] {
      Counter& shared = counters.WithLabels({"shared"});
      for (int i = 0; i < kIterations; ++i) {
        shared.Increment();
        // Children created concurrently, by several threads for the same labels.
        counters.WithLabels({"k" + std::to_string(i % 16)}).Increment(0.5);
        gauge.Increment();
        histograms.WithLabels({t % 2 == 0 ? "even" : "odd"}).Observe(0.001 * (i % 100));
        gauge.Decrement();
      }
    });
  }
  for (std::thread& thread : threads) thread.join();
  done.store(true);
  scraper.join();

  EXPECT_EQ(counters.WithLabels({"shared"}).value(), kThreads * kIterations);
  double spread = 0;
  for (int k = 0; k < 16; ++k) spread += counters.WithLabels({"k" + std::to_string(k)}).value();
  EXPECT_EQ(spread, 0.5 * kThreads * kIterations);
  EXPECT_EQ(gauge.value(), 0);
  EXPECT_EQ(histograms.WithLabels({"even"}).snapshot().count, kThreads / 2 * kIterations);
  EXPECT_EQ(histograms.WithLabels({"odd"}).snapshot().cumulative_counts.back(),
            kThreads / 2 * kIterations);
}

TEST(NameTest, PrometheusDataModel) {
  for (const char* name :
       {"a", "_", ":", "rigless_requests_total", "job:rate5m", "A1_b:c", "__x"}) {
    EXPECT_TRUE(IsValidMetricName(name)) << name;
  }
  for (const char* name : {"", "1a", "a-b", "a b", "a.b", "é"}) {
    EXPECT_FALSE(IsValidMetricName(name)) << name;
  }
  for (const char* name : {"a", "_", "_a", "method", "Code_2"}) {
    EXPECT_TRUE(IsValidLabelName(name)) << name;
  }
  for (const char* name : {"", "__", "__name__", "1a", "a:b", "a-b", "é"}) {
    EXPECT_FALSE(IsValidLabelName(name)) << name;
  }
}

// Registration mistakes are programming errors: the process aborts with a message.
class RegistryDeathTest : public testing::Test {
 protected:
  void SetUp() override { GTEST_FLAG_SET(death_test_style, "threadsafe"); }
  Registry registry_;
};

TEST_F(RegistryDeathTest, InvalidMetricName) {
  EXPECT_DEATH(registry_.AddGauge("1abc", "", {}), "invalid metric name '1abc'");
  EXPECT_DEATH(registry_.AddGauge("a-b", "", {}), "invalid metric name");
  EXPECT_DEATH(registry_.AddGauge("", "", {}), "invalid metric name");
}

TEST_F(RegistryDeathTest, CounterWithoutTotalSuffix) {
  EXPECT_DEATH(registry_.AddCounter("rigless_requests", "", {}), "must end in _total");
  EXPECT_DEATH(registry_.AddCallbackCounter("hits", "", {}, {}), "must end in _total");
}

TEST_F(RegistryDeathTest, InvalidLabelNames) {
  EXPECT_DEATH(registry_.AddGauge("g", "", {"__reserved"}), "invalid label name '__reserved'");
  EXPECT_DEATH(registry_.AddGauge("g", "", {"1a"}), "invalid label name");
  EXPECT_DEATH(registry_.AddGauge("g", "", {"a-b"}), "invalid label name");
  EXPECT_DEATH(registry_.AddGauge("g", "", {"code", "code"}), "repeats the label name 'code'");
  EXPECT_DEATH(registry_.AddHistogram("h", "", {"le"}, {1}), "label named 'le'");
}

TEST_F(RegistryDeathTest, DuplicateAndCollidingNames) {
  registry_.AddGauge("g", "", {});
  EXPECT_DEATH(registry_.AddGauge("g", "", {"x"}), "collides");
  registry_.AddHistogram("h_seconds", "", {}, {1});
  EXPECT_DEATH(registry_.AddGauge("h_seconds_count", "", {}), "collides");
  registry_.AddGauge("x_sum", "", {});
  EXPECT_DEATH(registry_.AddHistogram("x", "", {}, {1}), "collides");
}

TEST_F(RegistryDeathTest, BadBuckets) {
  EXPECT_DEATH(registry_.AddHistogram("h", "", {}, {1, 1}), "not strictly increasing");
  EXPECT_DEATH(registry_.AddHistogram("h", "", {}, {2, 1}), "not strictly increasing");
  EXPECT_DEATH(registry_.AddHistogram("h", "", {}, {std::numeric_limits<double>::quiet_NaN()}),
               "non-finite");
}

TEST_F(RegistryDeathTest, WrongNumberOfLabelValues) {
  Family<Counter>& family = registry_.AddCounter("c_total", "", {"method", "code"});
  EXPECT_DEATH(family.WithLabels({"Transfer"}), "2 label name\\(s\\) but was given 1");
  registry_.AddCallbackGauge("cb", "", {"kind"}, [] {
    return std::vector<CallbackSample>{{{}, 1}};
  });
  EXPECT_DEATH(registry_.Serialize(), "'cb' has 1 label name\\(s\\) but was given 0");
}

}  // namespace
}  // namespace rigless::metrics
