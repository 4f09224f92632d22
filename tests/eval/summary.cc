#include "tests/eval/summary.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iomanip>
#include <map>
#include <sstream>

#ifndef REACQ_EVAL_GIT
#define REACQ_EVAL_GIT "unknown"
#endif

namespace reacq::eval {
namespace {

using nlohmann::json;

json Number(double v) { return std::isfinite(v) ? json(v) : json(nullptr); }

json MetricsJson(const Counts& c) {
  const Rates r = ComputeRates(c);
  json j;
  j["frames"] = c.frames;
  j["truth"] = c.truth;
  j["tp"] = c.tp;
  j["fp"] = c.fp;
  j["precision"] = Number(r.precision);
  j["recall"] = Number(r.recall);
  j["f1"] = Number(r.f1);
  j["centre_recall"] = Number(r.centre_recall);
  j["mean_iou_tp"] = Number(r.mean_iou);
  j["absent_frames"] = c.absent_frames;
  j["fp_on_absent"] = c.fp_on_absent;
  json bins = json::array();
  for (int b = 0; b < kNumScaleBins; ++b) {
    bins.push_back({{"bin", ScaleBinLabel(b)},
                    {"truth", c.bin_truth[b]},
                    {"tp", c.bin_tp[b]},
                    {"recall", Number(r.bin_recall[b])}});
  }
  j["recall_by_scale"] = bins;
  return j;
}

std::string Fixed(double v, int digits = 3) {
  if (!std::isfinite(v)) return "-";
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.*f", digits, v);
  return buf;
}

std::string Pad(const std::string& s, size_t width, bool left = false) {
  if (s.size() >= width) return s;
  return left ? s + std::string(width - s.size(), ' ') : std::string(width - s.size(), ' ') + s;
}

}  // namespace

std::vector<RunGroup> GroupRuns(const EvalConfig& config, const std::vector<SequenceRun>& runs) {
  std::vector<RunGroup> groups;
  for (const MethodSpec& m : config.methods) {
    for (int stride : config.strides) {
      RunGroup g;
      g.method = m.label;
      g.kind = m.kind;
      g.stride = stride;
      for (const SequenceRun& r : runs) {
        if (r.method != m.label || r.stride != stride) continue;
        g.runs.push_back(&r);
        g.overall.Add(r.counts);
        g.detect_ms_total += r.detect_ms_total;
        g.detect_cpu_ms_total += r.detect_cpu_ms_total;
        g.frames_timed += static_cast<int64_t>(r.frames.size());
      }
      // A method may not run at every stride (a revisit pass runs at stride 10 only).
      if (!g.runs.empty()) groups.push_back(std::move(g));
    }
  }
  return groups;
}

json ViewSeries(const SequenceRun& run) {
  json series = json::array();
  int last = -2;
  for (size_t i = 0; i < run.frames.size(); ++i) {
    const FrameRecord& f = run.frames[i];
    if (f.num_views < 0) continue;
    if (f.num_views != last || i + 1 == run.frames.size() || series.empty()) {
      series.push_back({f.frame, f.num_views});
      last = f.num_views;
    }
  }
  return series;
}

json SourcesJson(const SourceCounts& c) {
  json j;
  j["reacquired_tp"] = c.reacquired_tp;
  j["reacquired_fp"] = c.reacquired_fp;
  j["tracked_tp"] = c.tracked_tp;
  j["tracked_fp"] = c.tracked_fp;
  j["bridged_tp"] = c.bridged_tp;
  j["bridged_fp"] = c.bridged_fp;
  j["views_added"] = c.views_added;
  j["views_added_guided"] = c.views_added_guided;
  j["views_added_off_truth"] = c.views_added_off;
  j["views_added_off_truth_guided"] = c.views_added_off_guided;
  return j;
}

json BuildSummary(const EvalConfig& config, const std::vector<RunGroup>& groups, double wall_s) {
  json j;
  j["tool"] = "reacq-eval";
  j["source_version"] = REACQ_EVAL_GIT;
  j["command_line"] = config.command_line;
  j["preset"] = config.preset;
  j["strides"] = config.strides;
  j["max_frames"] = config.max_frames;
  j["jobs"] = config.jobs;
  j["wall_s"] = wall_s;
  j["iou_threshold"] = kMinIoU;
  json methods = json::array();
  for (const MethodSpec& m : config.methods) {
    json mj;
    mj["label"] = m.label;
    mj["kind"] = m.kind;
    if (m.is_engine()) {
      json options;
      for (const OptionInfo& info : DescribeOptions()) {
        auto value = GetOption(m.engine, info.name);
        options[info.name] = value.ok() ? *value : std::string("?");
      }
      mj["options"] = options;
    }
    json overrides = json::object();
    for (const auto& [k, v] : config.overrides) overrides[k] = v;
    for (const auto& [k, v] : m.overrides) overrides[k] = v;
    mj["overrides"] = overrides;
    methods.push_back(mj);
  }
  j["methods"] = methods;
  json runs = json::array();
  for (const RunGroup& g : groups) {
    json gj;
    gj["method"] = g.method;
    gj["kind"] = g.kind;
    gj["stride"] = g.stride;
    json seqs = json::array();
    for (const SequenceRun* r : g.runs) {
      json s = MetricsJson(r->counts);
      s["sequence"] = r->sequence;
      s["frames_planned"] = r->planned_frames;
      s["ms_per_frame"] = r->ms_per_frame();
      s["cpu_ms_per_frame"] = r->cpu_ms_per_frame();
      s["teach_ms"] = r->teach_ms;
      s["wall_s"] = r->wall_s;
      s["views_after_teach"] = r->views_after_teach;
      const json series = ViewSeries(*r);
      s["views_final"] =
          series.empty()
              ? json(r->views_after_teach >= 0 ? json(r->views_after_teach) : json(nullptr))
              : series.back()[1];
      s["views_series"] = series;
      s["teach_error"] = r->teach_error.empty() ? json(nullptr) : json(r->teach_error);
      s["detect_errors"] = r->detect_errors;
      s["errors"] = r->errors;
      s["aborted"] = r->aborted;
      s["sources"] = SourcesJson(r->sources);
      s["cross_detections"] = r->cross_detections;
      s["overlaps_resolved"] = r->overlaps_resolved;
      seqs.push_back(s);
    }
    gj["sequences"] = seqs;
    json overall = MetricsJson(g.overall);
    overall["ms_per_frame"] =
        g.frames_timed > 0 ? g.detect_ms_total / static_cast<double>(g.frames_timed) : 0.0;
    overall["cpu_ms_per_frame"] =
        g.frames_timed > 0 ? g.detect_cpu_ms_total / static_cast<double>(g.frames_timed) : 0.0;
    SourceCounts all;
    int64_t cross = 0, overlaps = 0;
    for (const SequenceRun* r : g.runs) {
      all.Add(r->sources);
      cross += r->cross_detections;
      overlaps += r->overlaps_resolved;
    }
    overall["sources"] = SourcesJson(all);
    overall["cross_detections"] = cross;
    overall["overlaps_resolved"] = overlaps;
    gj["overall"] = overall;
    runs.push_back(gj);
  }
  j["runs"] = runs;
  return j;
}

void PrintTable(const std::vector<RunGroup>& groups, std::ostream& out) {
  size_t mw = 6, sw = 8;
  for (const RunGroup& g : groups) {
    mw = std::max(mw, g.method.size());
    for (const SequenceRun* r : g.runs) sw = std::max(sw, r->sequence.size());
  }
  auto header = [&](std::ostream& o) {
    o << Pad("method", mw, true) << " " << Pad("stride", 6) << "  " << Pad("sequence", sw, true);
  };
  out << "\nDetection at IoU >= 0.5 (precision TP/(TP+FP), recall TP/truth; ctr-R: centre of a "
         "detection in the box; mIoU: of TPs;\nabsent: frames without the object, FP@abs: "
         "detections there; views: in the model at the end;\nms/f: wall time of the method's call "
         "per frame, cpu/f: its thread's CPU time)\n";
  header(out);
  out << Pad("frames", 7) << Pad("truth", 7) << Pad("TP", 6) << Pad("FP", 6) << Pad("prec", 7)
      << Pad("recall", 7) << Pad("F1", 7) << Pad("ctr-R", 7) << Pad("mIoU", 7) << Pad("absent", 7)
      << Pad("FP@abs", 7) << Pad("views", 6) << Pad("ms/f", 8) << Pad("cpu/f", 8) << "\n";
  auto row = [&](const std::string& method, int stride, const std::string& seq, const Counts& c,
                 const std::string& views, double ms, double cpu_ms, const std::string& note) {
    const Rates r = ComputeRates(c);
    out << Pad(method, mw, true) << " " << Pad(std::to_string(stride), 6) << "  "
        << Pad(seq, sw, true) << Pad(std::to_string(c.frames), 7) << Pad(std::to_string(c.truth), 7)
        << Pad(std::to_string(c.tp), 6) << Pad(std::to_string(c.fp), 6)
        << Pad(Fixed(r.precision), 7) << Pad(Fixed(r.recall), 7) << Pad(Fixed(r.f1), 7)
        << Pad(Fixed(r.centre_recall), 7) << Pad(Fixed(r.mean_iou), 7)
        << Pad(std::to_string(c.absent_frames), 7) << Pad(std::to_string(c.fp_on_absent), 7)
        << Pad(views, 6) << Pad(Fixed(ms, 1), 8) << Pad(Fixed(cpu_ms, 1), 8) << note << "\n";
  };
  for (const RunGroup& g : groups) {
    for (const SequenceRun* r : g.runs) {
      const json series = ViewSeries(*r);
      std::string views = "-";
      if (!series.empty()) {
        views = std::to_string(series.back()[1].get<int>());
      } else if (r->views_after_teach >= 0) {
        views = std::to_string(r->views_after_teach);
      }
      std::string note;
      if (!r->teach_error.empty()) note += "  [teach failed: " + r->teach_error + "]";
      if (r->detect_errors > 0) note += "  [" + std::to_string(r->detect_errors) + " errors]";
      if (r->aborted) note += "  [aborted]";
      row(g.method, g.stride, r->sequence, r->counts, views, r->ms_per_frame(),
          r->cpu_ms_per_frame(), note);
    }
    if (g.runs.size() > 1) {
      const double n = static_cast<double>(std::max<int64_t>(g.frames_timed, 1));
      row(g.method, g.stride, "OVERALL", g.overall, "", g.detect_ms_total / n,
          g.detect_cpu_ms_total / n, "");
    }
  }

  out << "\nRecall by scale change (ground-truth linear size / teach box's), recall (truth "
         "frames)\n";
  header(out);
  for (int b = 0; b < kNumScaleBins; ++b) out << Pad(ScaleBinLabel(b), 15);
  out << "\n";
  auto scale_row = [&](const std::string& method, int stride, const std::string& seq,
                       const Counts& c) {
    const Rates r = ComputeRates(c);
    out << Pad(method, mw, true) << " " << Pad(std::to_string(stride), 6) << "  "
        << Pad(seq, sw, true);
    for (int b = 0; b < kNumScaleBins; ++b) {
      out << Pad(Fixed(r.bin_recall[b], 2) + " (" + std::to_string(c.bin_truth[b]) + ")", 15);
    }
    out << "\n";
  };
  for (const RunGroup& g : groups) {
    for (const SequenceRun* r : g.runs) scale_row(g.method, g.stride, r->sequence, r->counts);
    if (g.runs.size() > 1) scale_row(g.method, g.stride, "OVERALL", g.overall);
  }

  // Where the engine's results came from, and the drift check on the views it added.
  bool any_engine = false;
  for (const RunGroup& g : groups) {
    for (const SequenceRun* r : g.runs) {
      any_engine |= r->sources.reacquired_tp + r->sources.reacquired_fp + r->sources.tracked_tp +
                        r->sources.tracked_fp + r->sources.views_added >
                    0;
    }
  }
  if (any_engine) {
    out << "\nEngine results by source (TP/FP of reacquired = verified, tracked = track only; "
           "brdg: of the tracked ones, those the appearance bridge reported) and "
           "views added (guided: from a guided match; off: region IoU < 0.5 with the truth)\n";
    header(out);
    out << Pad("reacq TP", 9) << Pad("reacq FP", 9) << Pad("track TP", 9) << Pad("track FP", 9)
        << Pad("brdg TP", 9) << Pad("brdg FP", 9) << Pad("+views", 7) << Pad("guided", 7)
        << Pad("off", 5) << Pad("off(g)", 7) << "\n";
    auto source_row = [&](const std::string& method, int stride, const std::string& seq,
                          const SourceCounts& c) {
      out << Pad(method, mw, true) << " " << Pad(std::to_string(stride), 6) << "  "
          << Pad(seq, sw, true) << Pad(std::to_string(c.reacquired_tp), 9)
          << Pad(std::to_string(c.reacquired_fp), 9) << Pad(std::to_string(c.tracked_tp), 9)
          << Pad(std::to_string(c.tracked_fp), 9)
          << Pad(std::to_string(c.bridged_tp), 9) << Pad(std::to_string(c.bridged_fp), 9)
          << Pad(std::to_string(c.views_added), 7)
          << Pad(std::to_string(c.views_added_guided), 7)
          << Pad(std::to_string(c.views_added_off), 5)
          << Pad(std::to_string(c.views_added_off_guided), 7) << "\n";
    };
    for (const RunGroup& g : groups) {
      SourceCounts all;
      for (const SequenceRun* r : g.runs) {
        source_row(g.method, g.stride, r->sequence, r->sources);
        all.Add(r->sources);
      }
      if (g.runs.size() > 1) source_row(g.method, g.stride, "OVERALL", all);
    }
  }

  // Side by side: F1 (precision/recall) per sequence, one column per (method, stride).
  if (groups.size() > 1) {
    out << "\nF1 (precision / recall), side by side\n" << Pad("sequence", sw, true);
    std::vector<std::string> columns;
    for (const RunGroup& g : groups) columns.push_back(g.method + " s" + std::to_string(g.stride));
    size_t cw = 18;
    for (const std::string& c : columns) cw = std::max(cw, c.size() + 2);
    for (const std::string& c : columns) out << Pad(c, cw);
    out << "\n";
    std::vector<std::string> sequences;
    for (const RunGroup& g : groups) {
      for (const SequenceRun* r : g.runs) {
        if (std::find(sequences.begin(), sequences.end(), r->sequence) == sequences.end()) {
          sequences.push_back(r->sequence);
        }
      }
    }
    sequences.push_back("OVERALL");
    for (const std::string& seq : sequences) {
      out << Pad(seq, sw, true);
      for (const RunGroup& g : groups) {
        const Counts* c = seq == "OVERALL" ? &g.overall : nullptr;
        for (const SequenceRun* r : g.runs) {
          if (r->sequence == seq) c = &r->counts;
        }
        std::string cell = "-";
        if (c && c->frames > 0) {
          const Rates r = ComputeRates(*c);
          cell = Fixed(r.f1, 2) + " (" + Fixed(r.precision, 2) + "/" + Fixed(r.recall, 2) + ")";
        }
        out << Pad(cell, cw);
      }
      out << "\n";
    }
  }
}

void AddSiteSummary(const EvalConfig& config, const std::vector<SiteSummary>& sites,
                    json* summary) {
  json j;
  j["distractors"] = config.distractors;
  j["distractor_seed"] = config.distractor_seed;
  j["distractor_pool"] = config.distractor_pool;
  json runs = json::array();
  for (const SiteSummary& site : sites) {
    json r;
    r["method"] = site.method;
    r["stride"] = site.stride;
    r["error"] = site.error.empty() ? json(nullptr) : json(site.error);
    r["objects"] = site.stats.objects;
    r["sequence_objects"] = site.stats.sequence_objects;
    r["distractors"] = site.stats.distractors;
    r["distractor_draws"] = site.stats.distractor_draws;
    r["pool_images"] = site.stats.pool_images;
    r["excluded_pool_images"] = site.stats.excluded_pool_images;
    r["views_at_start"] = site.stats.views_at_start;
    r["views_at_end"] = site.stats.views_at_end;
    r["keypoints_at_start"] = site.stats.keypoints_at_start;
    r["build_s"] = site.stats.build_s;
    runs.push_back(r);
  }
  j["runs"] = runs;
  (*summary)["site"] = j;
}

void PrintSiteTable(const std::vector<SiteSummary>& sites, const std::vector<RunGroup>& groups,
                    std::ostream& out) {
  auto find = [&](const std::string& method, int stride) -> const RunGroup* {
    for (const RunGroup& g : groups) {
      if (g.method == method && g.stride == stride) return &g;
    }
    return nullptr;
  };
  auto find_run = [](const RunGroup* g, const std::string& seq) -> const Counts* {
    if (!g) return nullptr;
    if (seq == "OVERALL") return &g->overall;
    for (const SequenceRun* r : g->runs) {
      if (r->sequence == seq) return &r->counts;
    }
    return nullptr;
  };
  // The exhaustive reference: a one-object method whose label names matcher=exhaustive.
  std::string reference;
  for (const RunGroup& g : groups) {
    if (g.method.find("matcher=exhaustive") != std::string::npos &&
        g.method.find('@') == std::string::npos) {
      reference = g.method;
      break;
    }
  }
  out << "\nSite protocol: each sequence against one database of every object (P, R; d: site "
         "minus alone, in points;\ncross: detections of other objects on the sequence's frames; "
         "excl: detections dropped by the exclusivity rule)"
      << (reference.empty() ? "" : "; ex: alone with " + reference) << "\n";
  for (const SiteSummary& site : sites) {
    out << site.method << " stride " << site.stride << ": " << site.stats.objects
        << " objects (" << site.stats.sequence_objects << " of the sequences, "
        << site.stats.distractors << " distractors from " << site.stats.pool_images
        << " pool images";
    if (!site.stats.excluded_pool_images.empty()) {
      out << ", " << site.stats.excluded_pool_images.size() << " left out as showing a streamed "
          << "object";
    }
    out << "), " << site.stats.views_at_start << " views / " << site.stats.keypoints_at_start
        << " keypoints at start, " << site.stats.views_at_end << " views at the end, built in "
        << Fixed(site.stats.build_s, 1) << " s";
    if (!site.error.empty()) out << "  ERROR: " << site.error;
    out << "\n";
    const RunGroup* g = find(site.method, site.stride);
    const std::string alone_label = site.method.substr(0, site.method.rfind("@site"));
    const RunGroup* alone = find(alone_label, site.stride);
    const RunGroup* ex = reference.empty() ? nullptr : find(reference, site.stride);
    if (!g) continue;
    size_t sw = 8;
    for (const SequenceRun* r : g->runs) sw = std::max(sw, r->sequence.size());
    out << "  " << Pad("sequence", sw, true) << Pad("alone P", 9) << Pad("alone R", 9)
        << Pad("site P", 9) << Pad("site R", 9) << Pad("dP", 7) << Pad("dR", 7);
    if (ex) out << Pad("ex P", 8) << Pad("ex R", 8) << Pad("dP-ex", 7) << Pad("dR-ex", 7);
    out << Pad("cross", 7) << Pad("excl", 6) << "\n";
    std::vector<std::pair<std::string, const SequenceRun*>> rows;
    for (const SequenceRun* r : g->runs) rows.push_back({r->sequence, r});
    rows.push_back({"OVERALL", nullptr});
    for (const auto& [seq, run] : rows) {
      const Counts* c = find_run(g, seq);
      const Counts* a = find_run(alone, seq);
      const Counts* e = find_run(ex, seq);
      const Rates rs = ComputeRates(*c);
      const Rates ra = a ? ComputeRates(*a) : Rates{};
      auto pts = [](double x, double y) {
        if (!std::isfinite(x) || !std::isfinite(y)) return std::string("-");
        char buf[16];
        std::snprintf(buf, sizeof(buf), "%+.1f", 100.0 * (x - y));
        return std::string(buf);
      };
      out << "  " << Pad(seq, sw, true) << Pad(a ? Fixed(ra.precision) : "-", 9)
          << Pad(a ? Fixed(ra.recall) : "-", 9) << Pad(Fixed(rs.precision), 9)
          << Pad(Fixed(rs.recall), 9) << Pad(a ? pts(rs.precision, ra.precision) : "-", 7)
          << Pad(a ? pts(rs.recall, ra.recall) : "-", 7);
      if (ex) {
        const Rates re = e ? ComputeRates(*e) : Rates{};
        out << Pad(e ? Fixed(re.precision) : "-", 8) << Pad(e ? Fixed(re.recall) : "-", 8)
            << Pad(e ? pts(rs.precision, re.precision) : "-", 7)
            << Pad(e ? pts(rs.recall, re.recall) : "-", 7);
      }
      int64_t cross = 0, excl = 0;
      if (run) {
        cross = run->cross_detections;
        excl = run->overlaps_resolved;
      } else {
        for (const SequenceRun* r : g->runs) {
          cross += r->cross_detections;
          excl += r->overlaps_resolved;
        }
      }
      out << Pad(std::to_string(cross), 7) << Pad(std::to_string(excl), 6) << "\n";
    }
  }
}

StatusOr<CheckResult> CheckThresholds(const json& summary, const std::string& path,
                                      const std::string& set) {
  std::ifstream in(path);
  if (!in) return NotFound("--check: cannot read thresholds file " + path);
  json thresholds;
  try {
    thresholds = json::parse(in);
  } catch (const json::parse_error& e) {
    return InvalidArgument("--check: " + path + " is not valid JSON: " + e.what());
  }
  if (!thresholds.contains(set) || !thresholds[set].is_array()) {
    return InvalidArgument("--check: " + path + " has no \"" + set + "\" array");
  }
  CheckResult result;
  int index = 0;
  for (const json& check : thresholds[set]) {
    ++index;
    const std::string where = path + ": " + set + "[" + std::to_string(index - 1) + "]";
    if (!check.is_object() || !check.contains("sequence") || !check["sequence"].is_string()) {
      return InvalidArgument(where + " needs a \"sequence\" (a name or \"overall\")");
    }
    const std::string method = check.value("method", std::string("reacq"));
    const int stride = check.value("stride", 1);
    const std::string seq = check["sequence"].get<std::string>();
    const std::string what = method + " stride " + std::to_string(stride) + " " + seq;
    const json* metrics = nullptr;
    for (const json& run : summary["runs"]) {
      if (run["method"] != method || run["stride"] != stride) continue;
      if (seq == "overall") {
        metrics = &run["overall"];
      } else {
        for (const json& s : run["sequences"]) {
          if (s["sequence"] == seq) metrics = &s;
        }
      }
    }
    if (!metrics) {
      result.passed = false;
      result.lines.push_back("FAIL " + what + ": not in this run (a threshold without a result)");
      continue;
    }
    const std::map<std::string, std::string> keys = {
        {"min_precision", "precision"}, {"min_recall", "recall"}, {"min_f1", "f1"}};
    for (const auto& [key, field] : keys) {
      if (!check.contains(key)) continue;
      if (!check[key].is_number()) return InvalidArgument(where + ": " + key + " is not a number");
      const double minimum = check[key].get<double>();
      const json& v = (*metrics)[field];
      const bool ok = v.is_number() && v.get<double>() >= minimum;
      std::ostringstream line;
      line << (ok ? "PASS " : "FAIL ") << what << ": " << field << " "
           << (v.is_number() ? Fixed(v.get<double>()) : std::string("undefined")) << " (minimum "
           << Fixed(minimum) << ")";
      if (!ok) result.passed = false;
      result.lines.push_back(line.str());
    }
    if (check.contains("max_cross_detections")) {
      const int64_t maximum = check["max_cross_detections"].get<int64_t>();
      const int64_t v = metrics->value("cross_detections", int64_t{0});
      const bool ok = v <= maximum;
      if (!ok) result.passed = false;
      result.lines.push_back(std::string(ok ? "PASS " : "FAIL ") + what + ": cross_detections " +
                             std::to_string(v) + " (maximum " + std::to_string(maximum) + ")");
    }
    if (check.contains("max_fp_on_absent")) {
      const int64_t maximum = check["max_fp_on_absent"].get<int64_t>();
      const int64_t v = (*metrics)["fp_on_absent"].get<int64_t>();
      const bool ok = v <= maximum;
      if (!ok) result.passed = false;
      result.lines.push_back(std::string(ok ? "PASS " : "FAIL ") + what + ": fp_on_absent " +
                             std::to_string(v) + " (maximum " + std::to_string(maximum) + ")");
    }
  }
  return result;
}

namespace {

// "otb_car4~b2" -> ("otb_car4", "b2"); a loaded sequence's name has no tag.
std::pair<std::string, std::string> SplitVariant(const std::string& name) {
  const size_t at = name.find('~');
  if (at == std::string::npos) return {name, ""};
  return {name.substr(0, at), name.substr(at + 1)};
}

void AddToStat(const std::string& tag, const Rates& r, ProtocolStat* stat) {
  // Precision without detections counts as 1 (nothing wrong was said), recall without truth 1.
  const double f1 = r.f1;
  const double p = std::isfinite(r.precision) ? r.precision : 1.0;
  const double rc = std::isfinite(r.recall) ? r.recall : 1.0;
  if (stat->runs == 0 || f1 < stat->worst_f1) {
    stat->worst_f1 = f1;
    stat->worst = tag;
  }
  stat->mean_f1 += f1;
  stat->mean_precision += p;
  stat->mean_recall += rc;
  ++stat->runs;
}

void Finish(ProtocolStat* stat) {
  if (stat->runs == 0) return;
  stat->mean_f1 /= stat->runs;
  stat->mean_precision /= stat->runs;
  stat->mean_recall /= stat->runs;
}

json StatJson(const ProtocolStat& s) {
  if (s.runs == 0) return nullptr;
  return {{"runs", s.runs},           {"mean_f1", s.mean_f1},
          {"mean_precision", s.mean_precision}, {"mean_recall", s.mean_recall},
          {"worst_f1", s.worst_f1},   {"worst", s.worst.empty() ? "teach" : s.worst}};
}

}  // namespace

std::vector<RobustnessRow> Robustness(const std::vector<RunGroup>& groups) {
  std::vector<RobustnessRow> rows;
  for (const RunGroup& g : groups) {
    std::vector<RobustnessRow> group_rows;
    for (const SequenceRun* r : g.runs) {
      const auto [base, tag] = SplitVariant(r->sequence);
      auto it = std::find_if(group_rows.begin(), group_rows.end(),
                             [&](const RobustnessRow& row) { return row.sequence == base; });
      if (it == group_rows.end()) {
        RobustnessRow row;
        row.method = g.method;
        row.stride = g.stride;
        row.sequence = base;
        group_rows.push_back(row);
        it = group_rows.end() - 1;
      }
      const Rates rates = ComputeRates(r->counts);
      // A run with no evaluated frame, or with neither truth nor detection, says nothing.
      if (r->counts.frames == 0 || !std::isfinite(rates.f1)) continue;
      if (tag.rfind("sre-", 0) == 0) {
        AddToStat(tag, rates, &it->sre);
        continue;
      }
      AddToStat(tag, rates, tag.rfind("b", 0) == 0 ? &it->backward : &it->forward);
      AddToStat(tag, rates, &it->starts);
    }
    for (RobustnessRow& row : group_rows) {
      for (ProtocolStat* st : {&row.forward, &row.backward, &row.starts, &row.sre}) Finish(st);
      rows.push_back(row);
    }
  }
  return rows;
}

json RobustnessJson(const std::vector<RobustnessRow>& rows) {
  json out = json::array();
  for (const RobustnessRow& r : rows) {
    out.push_back({{"method", r.method},
                   {"stride", r.stride},
                   {"sequence", r.sequence},
                   {"forward", StatJson(r.forward)},
                   {"backward", StatJson(r.backward)},
                   {"starts", StatJson(r.starts)},
                   {"sre", StatJson(r.sre)}});
  }
  return out;
}

void PrintRobustnessTable(const std::vector<RunGroup>& groups, std::ostream& out) {
  const std::vector<RobustnessRow> rows = Robustness(groups);
  size_t mw = 6, sw = 8;
  for (const RobustnessRow& r : rows) {
    mw = std::max(mw, r.method.size());
    sw = std::max(sw, r.sequence.size());
  }
  const size_t aw = std::max<size_t>(9, sw + 1);
  out << "\nRobustness: F1 mean over the runs of each protocol, and the worst run (its variant:\n"
         "teach = teach.txt's start, f<k> forward start k, b<k> backward start k, sre-* a\n"
         "perturbed gesture); starts = forward and backward together; P: mean precision;\n"
         "runs with no evaluated frame or neither truth nor detection are left out; MEAN: the\n"
         "mean over sequences of their means, the worst sequence\n";
  out << Pad("method", mw, true) << " " << Pad("stride", 6) << "  " << Pad("sequence", sw, true)
      << Pad("starts", 7) << Pad("mean", 7) << Pad("P", 7) << Pad("worst", 7) << Pad("at", aw)
      << Pad("fwd", 7) << Pad("back", 7) << Pad("sre", 7) << Pad("worst", 7) << Pad("at", aw)
      << "\n";
  auto cell = [](const ProtocolStat& s, double v) { return s.runs ? Fixed(v) : std::string("-"); };
  std::string last_group;
  ProtocolStat overall_starts, overall_sre;
  auto flush_overall = [&](const std::string& method, int stride) {
    Finish(&overall_starts);
    Finish(&overall_sre);
    out << Pad(method, mw, true) << " " << Pad(std::to_string(stride), 6) << "  "
        << Pad("MEAN", sw, true) << Pad(std::to_string(overall_starts.runs), 7)
        << Pad(cell(overall_starts, overall_starts.mean_f1), 7)
        << Pad(cell(overall_starts, overall_starts.mean_precision), 7)
        << Pad(cell(overall_starts, overall_starts.worst_f1), 7) << Pad(overall_starts.worst, aw)
        << Pad("", 14) << Pad(cell(overall_sre, overall_sre.mean_f1), 7)
        << Pad(cell(overall_sre, overall_sre.worst_f1), 7) << Pad(overall_sre.worst, aw) << "\n";
    overall_starts = ProtocolStat();
    overall_sre = ProtocolStat();
  };
  std::string method;
  int stride = 0;
  for (const RobustnessRow& r : rows) {
    const std::string group = r.method + "/" + std::to_string(r.stride);
    if (!last_group.empty() && group != last_group) flush_overall(method, stride);
    last_group = group;
    method = r.method;
    stride = r.stride;
    out << Pad(r.method, mw, true) << " " << Pad(std::to_string(r.stride), 6) << "  "
        << Pad(r.sequence, sw, true) << Pad(std::to_string(r.starts.runs), 7)
        << Pad(cell(r.starts, r.starts.mean_f1), 7) << Pad(cell(r.starts, r.starts.mean_precision), 7)
        << Pad(cell(r.starts, r.starts.worst_f1), 7)
        << Pad(r.starts.runs ? (r.starts.worst.empty() ? "teach" : r.starts.worst) : "-", aw)
        << Pad(cell(r.forward, r.forward.mean_f1), 7) << Pad(cell(r.backward, r.backward.mean_f1), 7)
        << Pad(cell(r.sre, r.sre.mean_f1), 7) << Pad(cell(r.sre, r.sre.worst_f1), 7)
        << Pad(r.sre.runs ? r.sre.worst : "-", aw) << "\n";
    // The MEAN row: the mean over sequences of each sequence's mean; worst over sequences.
    for (auto [from, to] : {std::pair{&r.starts, &overall_starts}, std::pair{&r.sre, &overall_sre}}) {
      if (from->runs == 0) continue;
      if (to->runs == 0 || from->worst_f1 < to->worst_f1) {
        to->worst_f1 = from->worst_f1;
        to->worst = r.sequence;
      }
      to->mean_f1 += from->mean_f1;
      to->mean_precision += from->mean_precision;
      to->mean_recall += from->mean_recall;
      ++to->runs;
    }
  }
  if (!last_group.empty()) flush_overall(method, stride);
}

}  // namespace reacq::eval
