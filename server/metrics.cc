#include "server/metrics.h"

#include <unistd.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <limits>
#include <stdexcept>

namespace reacq::server {

std::string EscapeLabelValue(std::string_view value) {
  std::string out;
  out.reserve(value.size());
  for (const char c : value) {
    if (c == '\\') {
      out += "\\\\";
    } else if (c == '"') {
      out += "\\\"";
    } else if (c == '\n') {
      out += "\\n";
    } else {
      out += c;
    }
  }
  return out;
}

std::string EscapeHelp(std::string_view help) {
  std::string out;
  out.reserve(help.size());
  for (const char c : help) {
    if (c == '\\') {
      out += "\\\\";
    } else if (c == '\n') {
      out += "\\n";
    } else {
      out += c;
    }
  }
  return out;
}

std::string FormatSampleValue(double value) {
  if (std::isnan(value)) return "NaN";
  if (std::isinf(value)) return value > 0 ? "+Inf" : "-Inf";
  if (value == std::floor(value) && std::fabs(value) < 1e15) {
    char buf[32];
    std::snprintf(buf, sizeof(buf), "%.0f", value);
    return buf;
  }
  char buf[32];
  for (int precision = 6; precision <= 17; ++precision) {  // shortest that round-trips
    std::snprintf(buf, sizeof(buf), "%.*g", precision, value);
    if (std::strtod(buf, nullptr) == value) break;
  }
  return buf;
}

namespace {

bool NameChar(char c, bool first, bool colon) {
  const bool alpha = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '_';
  const bool digit = c >= '0' && c <= '9';
  return alpha || (colon && c == ':') || (!first && digit);
}

std::string RenderLabels(const MetricLabels& labels, const std::string& extra_name = "",
                         const std::string& extra_value = "") {
  if (labels.empty() && extra_name.empty()) return "";
  std::string out = "{";
  bool first = true;
  for (const auto& [name, value] : labels) {
    out += (first ? "" : ",") + name + "=\"" + EscapeLabelValue(value) + "\"";
    first = false;
  }
  if (!extra_name.empty()) {
    out += (first ? "" : ",") + extra_name + "=\"" + EscapeLabelValue(extra_value) + "\"";
  }
  return out + "}";
}

}  // namespace

bool ValidMetricName(std::string_view name) {
  if (name.empty()) return false;
  for (size_t i = 0; i < name.size(); ++i) {
    if (!NameChar(name[i], i == 0, /*colon=*/true)) return false;
  }
  return true;
}

bool ValidLabelName(std::string_view name) {
  if (name.empty() || name.substr(0, 2) == "__") return false;
  for (size_t i = 0; i < name.size(); ++i) {
    if (!NameChar(name[i], i == 0, /*colon=*/false)) return false;
  }
  return true;
}

void Metrics::Declare(const std::string& name, const std::string& help, Type type,
                      std::vector<double> bounds) {
  if (!ValidMetricName(name)) throw std::invalid_argument("bad metric name '" + name + "'");
  for (size_t i = 1; i < bounds.size(); ++i) {
    if (!(bounds[i] > bounds[i - 1])) throw std::invalid_argument(name + ": bounds not increasing");
  }
  std::lock_guard<std::mutex> lock(mutex_);
  if (index_.count(name) > 0) throw std::invalid_argument("metric '" + name + "' declared twice");
  index_[name] = families_.size();
  Family family;
  family.name = name;
  family.help = help;
  family.type = type;
  family.bounds = std::move(bounds);
  families_.push_back(std::move(family));
}

void Metrics::DeclareCounter(const std::string& name, const std::string& help) {
  Declare(name, help, Type::kCounter, {});
}
void Metrics::DeclareGauge(const std::string& name, const std::string& help) {
  Declare(name, help, Type::kGauge, {});
}
void Metrics::DeclareHistogram(const std::string& name, const std::string& help,
                               std::vector<double> bounds) {
  Declare(name, help, Type::kHistogram, std::move(bounds));
}

Metrics::Series& Metrics::SeriesLocked(const std::string& name, Type type,
                                       const MetricLabels& labels) {
  const auto it = index_.find(name);
  if (it == index_.end()) throw std::logic_error("metric '" + name + "' is not declared");
  Family& family = families_[it->second];
  if (family.type != type) throw std::logic_error("metric '" + name + "' has another type");
  for (const auto& [label, value] : labels) {
    if (!ValidLabelName(label) || (type == Type::kHistogram && label == "le")) {
      throw std::logic_error(name + ": bad label name '" + label + "'");
    }
  }
  std::string key = RenderLabels(labels);
  MetricLabels used = labels;
  if (family.series.count(key) == 0 && family.series.size() >= max_series_) {
    for (auto& [label, value] : used) value = "_other";  // bounded cardinality
    key = RenderLabels(used);
  }
  auto [series, inserted] = family.series.try_emplace(key);
  if (inserted) {
    series->second.labels = used;
    if (type == Type::kHistogram) series->second.buckets.assign(family.bounds.size() + 1, 0);
  }
  return series->second;
}

void Metrics::Add(const std::string& name, const MetricLabels& labels, double delta) {
  if (!(delta >= 0)) throw std::logic_error(name + ": a counter only goes up");
  std::lock_guard<std::mutex> lock(mutex_);
  SeriesLocked(name, Type::kCounter, labels).value += delta;
}

void Metrics::Set(const std::string& name, const MetricLabels& labels, double value) {
  std::lock_guard<std::mutex> lock(mutex_);
  SeriesLocked(name, Type::kGauge, labels).value = value;
}

void Metrics::Observe(const std::string& name, const MetricLabels& labels, double value) {
  std::lock_guard<std::mutex> lock(mutex_);
  Series& s = SeriesLocked(name, Type::kHistogram, labels);
  const std::vector<double>& bounds = families_[index_.at(name)].bounds;
  size_t bucket = bounds.size();  // +Inf
  for (size_t i = 0; i < bounds.size(); ++i) {
    if (value <= bounds[i]) {
      bucket = i;
      break;
    }
  }
  ++s.buckets[bucket];
  s.sum += value;
  ++s.count;
}

void Metrics::AddCollector(std::function<void(Metrics&)> collector) {
  std::lock_guard<std::mutex> lock(mutex_);
  collectors_.push_back(std::move(collector));
}

std::string Metrics::Render() {
  std::vector<std::function<void(Metrics&)>> collectors;
  {
    std::lock_guard<std::mutex> lock(mutex_);
    collectors = collectors_;
  }
  for (const auto& collect : collectors) collect(*this);

  std::lock_guard<std::mutex> lock(mutex_);
  std::string out;
  for (const Family& f : families_) {
    out += "# HELP " + f.name + " " + EscapeHelp(f.help) + "\n";
    out += "# TYPE " + f.name + " " +
           (f.type == Type::kCounter ? "counter"
            : f.type == Type::kGauge ? "gauge"
                                     : "histogram") +
           "\n";
    for (const auto& [key, s] : f.series) {
      if (f.type != Type::kHistogram) {
        out += f.name + key + " " + FormatSampleValue(s.value) + "\n";
        continue;
      }
      uint64_t cumulative = 0;
      for (size_t i = 0; i <= f.bounds.size(); ++i) {
        cumulative += s.buckets[i];
        const std::string le = i < f.bounds.size() ? FormatSampleValue(f.bounds[i]) : "+Inf";
        out += f.name + "_bucket" + RenderLabels(s.labels, "le", le) + " " +
               FormatSampleValue(static_cast<double>(cumulative)) + "\n";
      }
      out += f.name + "_sum" + key + " " + FormatSampleValue(s.sum) + "\n";
      out += f.name + "_count" + key + " " + FormatSampleValue(static_cast<double>(s.count)) + "\n";
    }
  }
  return out;
}

double ProcessResidentBytes() {
  std::ifstream statm("/proc/self/statm");
  long long size = 0, resident = 0;
  if (!(statm >> size >> resident)) return 0;
  return static_cast<double>(resident) * static_cast<double>(sysconf(_SC_PAGESIZE));
}

}  // namespace reacq::server
