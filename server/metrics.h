// The server's metrics and their Prometheus text exposition (format 0.0.4): counters, gauges
// and histograms in families with labels, rendered on each scrape of --metrics-listen. Small and
// self-contained (prometheus-cpp is not packaged in Debian 12): the escaping and formatting rules
// of the format are here and unit-tested (tests/server/metrics_test.cc).
//
// Thread-safe: every call takes one mutex (a map lookup per frame, negligible next to SIFT).
// Cardinality is bounded: a family holds at most max_series label sets; further ones are
// counted in one series whose label values are all "_other" (camera ids come from clients).
#pragma once

#include <cstddef>
#include <cstdint>
#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace reacq::server {

using MetricLabels = std::vector<std::pair<std::string, std::string>>;

// The format's rules, exposed for the tests.
// A label value: backslash, double quote and line feed become \\, \" and \n.
std::string EscapeLabelValue(std::string_view value);
// A HELP text: backslash and line feed become \\ and \n (quotes stay).
std::string EscapeHelp(std::string_view help);
// A sample value: integers without exponent or fraction ("3"), others shortest round-trip
// ("0.25"), and "+Inf", "-Inf", "NaN".
std::string FormatSampleValue(double value);
// [a-zA-Z_:][a-zA-Z0-9_:]* (metric names) and [a-zA-Z_][a-zA-Z0-9_]* not starting with "__"
// (label names).
bool ValidMetricName(std::string_view name);
bool ValidLabelName(std::string_view name);

class Metrics {
 public:
  explicit Metrics(size_t max_series = 64) : max_series_(max_series) {}

  // Declare each family once, before use (std::invalid_argument for a bad or repeated name).
  void DeclareCounter(const std::string& name, const std::string& help);
  void DeclareGauge(const std::string& name, const std::string& help);
  // `bounds`: the upper bounds of the buckets, increasing; +Inf is implied.
  void DeclareHistogram(const std::string& name, const std::string& help,
                        std::vector<double> bounds);

  // On an undeclared name or a family of another type these throw std::logic_error.
  void Add(const std::string& name, const MetricLabels& labels = {}, double delta = 1);
  void Set(const std::string& name, const MetricLabels& labels, double value);
  void Observe(const std::string& name, const MetricLabels& labels, double value);

  // Called at the start of each Render(), to Set gauges read at scrape time.
  void AddCollector(std::function<void(Metrics&)> collector);

  // The exposition: families in declaration order, series in label order.
  std::string Render();

 private:
  enum class Type { kCounter, kGauge, kHistogram };
  struct Series {
    MetricLabels labels;
    double value = 0;               // counter, gauge
    std::vector<uint64_t> buckets;  // histogram: per bound, not cumulative (+Inf last)
    double sum = 0;
    uint64_t count = 0;
  };
  struct Family {
    std::string name, help;
    Type type = Type::kCounter;
    std::vector<double> bounds;
    std::map<std::string, Series> series;  // by rendered labels
  };
  void Declare(const std::string& name, const std::string& help, Type type,
               std::vector<double> bounds);
  Series& SeriesLocked(const std::string& name, Type type, const MetricLabels& labels);

  const size_t max_series_;
  std::mutex mutex_;
  std::vector<Family> families_;
  std::map<std::string, size_t> index_;
  std::vector<std::function<void(Metrics&)>> collectors_;
};

// The resident set size of this process, bytes (/proc/self/statm); 0 when unknown.
double ProcessResidentBytes();

}  // namespace reacq::server
