// server/metrics.h: the Prometheus text exposition format's rules (escaping, values, names),
// the rendering of counters, gauges and histograms, the cardinality bound, and
// ParseMetricsListen. The scrape of a running server: tests/server/metrics_scrape_test.py.
#include "server/metrics.h"

#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <stdexcept>

#include "server/metrics_http.h"

namespace reacq::server {
namespace {

TEST(MetricsFormat, EscapesLabelValues) {
  EXPECT_EQ(EscapeLabelValue("plain"), "plain");
  EXPECT_EQ(EscapeLabelValue("a\"b"), "a\\\"b");
  EXPECT_EQ(EscapeLabelValue("a\\b"), "a\\\\b");
  EXPECT_EQ(EscapeLabelValue("a\nb"), "a\\nb");
  EXPECT_EQ(EscapeLabelValue("\\\"\n"), "\\\\\\\"\\n");
  EXPECT_EQ(EscapeLabelValue("caméra {x}"), "caméra {x}");  // UTF-8 and braces stay
}

TEST(MetricsFormat, EscapesHelpButNotQuotes) {
  EXPECT_EQ(EscapeHelp("say \"hi\""), "say \"hi\"");
  EXPECT_EQ(EscapeHelp("a\\b\nc"), "a\\\\b\\nc");
}

TEST(MetricsFormat, SampleValues) {
  EXPECT_EQ(FormatSampleValue(0), "0");
  EXPECT_EQ(FormatSampleValue(3), "3");
  EXPECT_EQ(FormatSampleValue(-12), "-12");
  EXPECT_EQ(FormatSampleValue(123456789012), "123456789012");
  EXPECT_EQ(FormatSampleValue(0.25), "0.25");
  EXPECT_EQ(FormatSampleValue(0.1), "0.1");
  EXPECT_EQ(std::stod(FormatSampleValue(1.0 / 3)), 1.0 / 3);  // round-trips
  EXPECT_EQ(FormatSampleValue(std::numeric_limits<double>::infinity()), "+Inf");
  EXPECT_EQ(FormatSampleValue(-std::numeric_limits<double>::infinity()), "-Inf");
  EXPECT_EQ(FormatSampleValue(std::nan("")), "NaN");
  EXPECT_EQ(std::stod(FormatSampleValue(1e20)), 1e20);
}

TEST(MetricsFormat, Names) {
  EXPECT_TRUE(ValidMetricName("reacq_frames_total"));
  EXPECT_TRUE(ValidMetricName("job:rate5m"));
  EXPECT_TRUE(ValidMetricName("_x"));
  EXPECT_FALSE(ValidMetricName(""));
  EXPECT_FALSE(ValidMetricName("1x"));
  EXPECT_FALSE(ValidMetricName("a-b"));
  EXPECT_FALSE(ValidMetricName("a b"));
  EXPECT_TRUE(ValidLabelName("camera"));
  EXPECT_FALSE(ValidLabelName("a:b"));
  EXPECT_FALSE(ValidLabelName("__reserved"));
  EXPECT_FALSE(ValidLabelName("9"));
}

TEST(Metrics, RendersCountersAndGaugesWithHelpAndType) {
  Metrics m;
  m.DeclareCounter("c_total", "A counter\nwith \\ two lines.");
  m.DeclareGauge("g", "A gauge.");
  m.Add("c_total", {{"camera", "front \"left\""}});
  m.Add("c_total", {{"camera", "front \"left\""}}, 2);
  m.Add("c_total", {{"camera", "back"}});
  m.Set("g", {}, 1.5);
  EXPECT_EQ(m.Render(),
            "# HELP c_total A counter\\nwith \\\\ two lines.\n"
            "# TYPE c_total counter\n"
            "c_total{camera=\"back\"} 1\n"
            "c_total{camera=\"front \\\"left\\\"\"} 3\n"
            "# HELP g A gauge.\n"
            "# TYPE g gauge\n"
            "g 1.5\n");
}

TEST(Metrics, HistogramBucketsAreCumulativeWithInfSumAndCount) {
  Metrics m;
  m.DeclareHistogram("h_seconds", "H.", {0.1, 1});
  m.Observe("h_seconds", {{"op", "x"}}, 0.05);
  m.Observe("h_seconds", {{"op", "x"}}, 0.1);  // on the bound: in its bucket (le)
  m.Observe("h_seconds", {{"op", "x"}}, 0.5);
  m.Observe("h_seconds", {{"op", "x"}}, 7);
  EXPECT_EQ(m.Render(),
            "# HELP h_seconds H.\n"
            "# TYPE h_seconds histogram\n"
            "h_seconds_bucket{op=\"x\",le=\"0.1\"} 2\n"
            "h_seconds_bucket{op=\"x\",le=\"1\"} 3\n"
            "h_seconds_bucket{op=\"x\",le=\"+Inf\"} 4\n"
            "h_seconds_sum{op=\"x\"} 7.65\n"
            "h_seconds_count{op=\"x\"} 4\n");
}

TEST(Metrics, CardinalityIsBounded) {
  Metrics m(/*max_series=*/2);
  m.DeclareCounter("c_total", "C.");
  for (int i = 0; i < 100; ++i) m.Add("c_total", {{"camera", "cam" + std::to_string(i)}});
  const std::string out = m.Render();
  EXPECT_NE(out.find("c_total{camera=\"cam0\"} 1\n"), std::string::npos) << out;
  EXPECT_NE(out.find("c_total{camera=\"cam1\"} 1\n"), std::string::npos) << out;
  EXPECT_NE(out.find("c_total{camera=\"_other\"} 98\n"), std::string::npos) << out;
  EXPECT_EQ(out.find("cam2"), std::string::npos) << out;
}

TEST(Metrics, CollectorsRunAtRender) {
  Metrics m;
  m.DeclareGauge("g", "G.");
  int calls = 0;
  m.AddCollector([&calls](Metrics& metrics) { metrics.Set("g", {}, ++calls); });
  EXPECT_NE(m.Render().find("\ng 1\n"), std::string::npos);
  EXPECT_NE(m.Render().find("\ng 2\n"), std::string::npos);
}

TEST(Metrics, MisuseThrows) {
  Metrics m;
  m.DeclareCounter("c_total", "C.");
  EXPECT_THROW(m.DeclareCounter("c_total", "again"), std::invalid_argument);
  EXPECT_THROW(m.DeclareGauge("bad-name", "x"), std::invalid_argument);
  EXPECT_THROW(m.DeclareHistogram("h", "x", {1, 0.5}), std::invalid_argument);
  EXPECT_THROW(m.Add("nope"), std::logic_error);
  EXPECT_THROW(m.Set("c_total", {}, 1), std::logic_error);  // a counter is not set
  EXPECT_THROW(m.Add("c_total", {}, -1), std::logic_error);
  EXPECT_THROW(m.Add("c_total", {{"bad label", "x"}}), std::logic_error);
}

TEST(MetricsListen, Forms) {
  std::string host;
  int port = -1;
  ASSERT_TRUE(ParseMetricsListen("127.0.0.1:9100", &host, &port).ok());
  EXPECT_EQ(host, "127.0.0.1");
  EXPECT_EQ(port, 9100);
  ASSERT_TRUE(ParseMetricsListen(":9101", &host, &port).ok());
  EXPECT_EQ(host, "127.0.0.1");
  EXPECT_EQ(port, 9101);
  ASSERT_TRUE(ParseMetricsListen("9102", &host, &port).ok());
  EXPECT_EQ(host, "127.0.0.1");
  ASSERT_TRUE(ParseMetricsListen("[::1]:0", &host, &port).ok());
  EXPECT_EQ(host, "::1");
  EXPECT_EQ(port, 0);
  for (const char* bad : {"", "host:", "host:x", "host:65536", "host:-1", "a:123456"}) {
    EXPECT_FALSE(ParseMetricsListen(bad, &host, &port).ok()) << bad;
  }
}

}  // namespace
}  // namespace reacq::server
