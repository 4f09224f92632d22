#include "tests/eval/report.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <ctime>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#ifndef REACQ_EVAL_GIT
#define REACQ_EVAL_GIT "unknown"
#endif

namespace reacq::eval {
namespace {

constexpr int kThumbWidthPx = 240;

std::string Escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&':
        out += "&amp;";
        break;
      case '<':
        out += "&lt;";
        break;
      case '>':
        out += "&gt;";
        break;
      case '"':
        out += "&quot;";
        break;
      default:
        out += c;
    }
  }
  return out;
}

std::string Fixed(double v, int digits = 2) {
  if (!std::isfinite(v)) return "&ndash;";
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.*f", digits, v);
  return buf;
}

std::string Num(double v) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%.1f", v);
  return buf;
}

// A colour per method (by its position in --method), stable across the page.
std::string MethodColour(size_t index) {
  static const char* const kPalette[] = {"#d62728", "#1f77b4", "#2ca02c", "#9467bd", "#ff7f0e",
                                         "#8c564b", "#e377c2", "#17becf", "#7f7f7f", "#bcbd22"};
  return kPalette[index % (sizeof(kPalette) / sizeof(kPalette[0]))];
}

// F1 as a cell background: red (0) to green (1).
std::string HeatColour(double v) {
  if (!std::isfinite(v)) return "#f4f4f4";
  char buf[48];
  std::snprintf(buf, sizeof(buf), "hsl(%d, 65%%, %d%%)", static_cast<int>(v * 120.0),
                static_cast<int>(88 - 6 * v));
  return buf;
}

struct Series {
  std::string colour;
  bool dashed = false;
  bool step = false;                              // a step function (views over time)
  std::vector<std::pair<double, double>> points;  // NaN y: a gap
  std::string title;
};

struct Plot {
  int width = 520, height = 300;
  double x_min = 0, x_max = 1, y_min = 0, y_max = 1;
  std::vector<std::pair<double, std::string>> x_ticks, y_ticks;
  std::string x_label, y_label;
  std::vector<std::pair<double, double>> bands;  // grey x intervals
  std::vector<Series> series;
  bool markers = false;
};

std::string RenderPlot(const Plot& p) {
  const double left = 46, right = 12, top = 12, bottom = 42;
  const double w = p.width - left - right, h = p.height - top - bottom;
  auto X = [&](double x) { return left + (x - p.x_min) / (p.x_max - p.x_min) * w; };
  auto Y = [&](double y) { return top + h - (y - p.y_min) / (p.y_max - p.y_min) * h; };
  std::ostringstream s;
  s << "<svg class=\"plot\" xmlns=\"http://www.w3.org/2000/svg\" width=\"" << p.width
    << "\" height=\"" << p.height << "\" viewBox=\"0 0 " << p.width << " " << p.height << "\">";
  s << "<rect x=\"" << left << "\" y=\"" << top << "\" width=\"" << w << "\" height=\"" << h
    << "\" fill=\"#fff\" stroke=\"#bbb\"/>";
  for (const auto& [x0, x1] : p.bands) {
    s << "<rect x=\"" << Num(X(x0)) << "\" y=\"" << top << "\" width=\""
      << Num(std::max(1.0, X(x1) - X(x0))) << "\" height=\"" << h
      << "\" fill=\"#d9d9d9\" opacity=\"0.7\"><title>object absent</title></rect>";
  }
  for (const auto& [y, label] : p.y_ticks) {
    s << "<line x1=\"" << left << "\" x2=\"" << left + w << "\" y1=\"" << Num(Y(y)) << "\" y2=\""
      << Num(Y(y)) << "\" stroke=\"#eee\"/>";
    s << "<text x=\"" << left - 5 << "\" y=\"" << Num(Y(y) + 4)
      << "\" text-anchor=\"end\" class=\"tick\">" << Escape(label) << "</text>";
  }
  for (const auto& [x, label] : p.x_ticks) {
    s << "<line x1=\"" << Num(X(x)) << "\" x2=\"" << Num(X(x)) << "\" y1=\"" << top + h
      << "\" y2=\"" << top + h + 4 << "\" stroke=\"#888\"/>";
    s << "<text x=\"" << Num(X(x)) << "\" y=\"" << top + h + 16
      << "\" text-anchor=\"middle\" class=\"tick\">" << Escape(label) << "</text>";
  }
  s << "<text x=\"" << left + w / 2 << "\" y=\"" << p.height - 6
    << "\" text-anchor=\"middle\" class=\"axis\">" << Escape(p.x_label) << "</text>";
  s << "<text transform=\"translate(12," << top + h / 2
    << ") rotate(-90)\" text-anchor=\"middle\" class=\"axis\">" << Escape(p.y_label) << "</text>";
  for (size_t index = 0; index < p.series.size(); ++index) {
    const Series& series = p.series[index];
    // Earlier series are drawn wider, so that a later identical one (single-view on reacq) leaves
    // it visible as an outline.
    const double width = 2.0 + 1.2 * static_cast<double>(p.series.size() - 1 - index);
    std::ostringstream d;
    bool pen = false;
    for (const auto& [x, y] : series.points) {
      if (!std::isfinite(y)) {
        pen = false;
        continue;
      }
      if (!pen) {
        d << "M" << Num(X(x)) << " " << Num(Y(y));
      } else if (series.step) {
        d << " H" << Num(X(x)) << " V" << Num(Y(y));
      } else {
        d << " L" << Num(X(x)) << " " << Num(Y(y));
      }
      pen = true;
    }
    s << "<path d=\"" << d.str() << "\" fill=\"none\" stroke=\"" << series.colour
      << "\" stroke-width=\"" << Num(std::min(width, 6.0)) << "\""
      << (series.dashed ? " stroke-dasharray=\"7 4\"" : "") << " stroke-linejoin=\"round\"><title>"
      << Escape(series.title) << "</title></path>";
    if (p.markers) {
      for (const auto& [x, y] : series.points) {
        if (!std::isfinite(y)) continue;
        s << "<circle cx=\"" << Num(X(x)) << "\" cy=\"" << Num(Y(y)) << "\" r=\""
          << Num(std::min(2.5 + 0.9 * static_cast<double>(p.series.size() - 1 - index), 7.0))
          << "\" fill=\"" << (series.dashed ? "#fff" : series.colour) << "\" stroke=\""
          << series.colour << "\" stroke-width=\"1.6\"><title>" << Escape(series.title) << ": "
          << Fixed(y) << "</title></circle>";
      }
    }
  }
  s << "</svg>";
  return s.str();
}

std::string LegendItem(const std::string& colour, bool dashed, const std::string& label) {
  std::ostringstream s;
  s << "<span class=\"legend-item\"><svg width=\"28\" height=\"10\"><line x1=\"1\" y1=\"5\" "
       "x2=\"27\" y2=\"5\" stroke=\""
    << colour << "\" stroke-width=\"2.5\"" << (dashed ? " stroke-dasharray=\"6 3\"" : "")
    << "/></svg>" << Escape(label) << "</span>";
  return s.str();
}

const Sequence* FindSequence(const std::vector<Sequence>& sequences, const std::string& name) {
  for (const Sequence& s : sequences) {
    if (s.name == name) return &s;
  }
  return nullptr;
}

size_t MethodIndex(const EvalConfig& config, const std::string& label) {
  for (size_t i = 0; i < config.methods.size(); ++i) {
    if (config.methods[i].label == label) return i;
  }
  return 0;
}

std::vector<std::string> SequenceNames(const std::vector<RunGroup>& groups) {
  std::vector<std::string> names;
  for (const RunGroup& g : groups) {
    for (const SequenceRun* r : g.runs) {
      if (std::find(names.begin(), names.end(), r->sequence) == names.end()) {
        names.push_back(r->sequence);
      }
    }
  }
  return names;
}

const SequenceRun* FindRun(const RunGroup& g, const std::string& seq) {
  for (const SequenceRun* r : g.runs) {
    if (r->sequence == seq) return r;
  }
  return nullptr;
}

// ---------------------------------------------------------------------------------------------
std::string SummaryTables(const EvalConfig& config, const std::vector<RunGroup>& groups) {
  std::ostringstream s;
  const std::vector<std::string> seqs = SequenceNames(groups);
  s << "<div class=\"tables\">";
  for (int stride : config.strides) {
    std::vector<const RunGroup*> cols;
    for (const RunGroup& g : groups) {
      if (g.stride == stride) cols.push_back(&g);
    }
    s << "<div><h3>"
      << (stride == 1 ? "Every frame" : "Every " + std::to_string(stride) + "th frame")
      << " <span class=\"dim\">(--stride " << stride << ")</span></h3>";
    s << "<table class=\"summary\"><thead><tr><th>sequence</th>";
    for (const RunGroup* g : cols) {
      s << "<th><span class=\"swatch\" style=\"background:"
        << MethodColour(MethodIndex(config, g->method)) << "\"></span>" << Escape(g->method)
        << "</th>";
    }
    s << "</tr></thead><tbody>";
    std::vector<std::string> rows = seqs;
    rows.push_back("overall");
    for (const std::string& seq : rows) {
      const bool overall = seq == "overall";
      double best = -1;
      std::vector<const Counts*> counts;
      for (const RunGroup* g : cols) {
        const SequenceRun* r = overall ? nullptr : FindRun(*g, seq);
        const Counts* c = overall ? &g->overall : (r ? &r->counts : nullptr);
        counts.push_back(c);
        if (c && c->frames > 0) {
          const double f1 = ComputeRates(*c).f1;
          if (std::isfinite(f1)) best = std::max(best, f1);
        }
      }
      s << "<tr" << (overall ? " class=\"overall\"" : "") << "><th>" << Escape(seq) << "</th>";
      for (size_t i = 0; i < cols.size(); ++i) {
        const Counts* c = counts[i];
        if (!c || c->frames == 0) {
          s << "<td class=\"na\" title=\"no evaluated frame at this stride\">&ndash;</td>";
          continue;
        }
        const Rates r = ComputeRates(*c);
        const bool is_best = std::isfinite(r.f1) && r.f1 >= best - 1e-9 && cols.size() > 1;
        s << "<td style=\"background:" << HeatColour(r.f1) << "\"><div class=\"f1"
          << (is_best ? " best" : "") << "\">" << Fixed(r.f1) << "</div><div class=\"pr\">P "
          << Fixed(r.precision) << " &middot; R " << Fixed(r.recall) << "</div>";
        if (!overall) {
          const SequenceRun* run = FindRun(*cols[i], seq);
          if (run && !run->teach_error.empty()) {
            s << "<div class=\"pr warn\" title=\"" << Escape(run->teach_error)
              << "\">teach failed</div>";
          }
        }
        if (c->absent_frames > 0) {
          s << "<div class=\"pr" << (c->fp_on_absent > 0 ? " warn" : "") << "\">FP on absent "
            << c->fp_on_absent << "/" << c->absent_frames << "</div>";
        }
        if (cols[i]->method.size() > 5 &&
            cols[i]->method.compare(cols[i]->method.size() - 5, 5, "@site") == 0) {
          int64_t cross = 0, excl = 0;
          for (const SequenceRun* run : cols[i]->runs) {
            if (!overall && run->sequence != seq) continue;
            cross += run->cross_detections;
            excl += run->overlaps_resolved;
          }
          s << "<div class=\"pr" << (cross > 0 ? " warn" : "")
            << "\" title=\"detections of other objects on this sequence's frames; decisions of "
               "the exclusivity rule\">cross " << cross << " &middot; excl " << excl << "</div>";
        }
        s << "</td>";
      }
      s << "</tr>";
    }
    s << "</tbody></table></div>";
  }
  s << "</div><p class=\"note\">F1, precision (P) and recall (R) at IoU &ge; 0.5 of the reported "
       "region's bounding box with the ground-truth box; bold: best of the row. &ldquo;FP on "
       "absent&rdquo;: detections on frames where the object is not visible / number of such "
       "frames. Site runs (&lt;method&gt;@site): the sequence against one database of every "
       "object; cross: detections of any other object on its frames (false by construction), "
       "excl: detections dropped by the exclusivity rule.</p>";
  return s.str();
}

std::string DetailTable(const std::vector<RunGroup>& groups) {
  std::ostringstream s;
  s << "<details><summary>All figures (per method, stride and sequence)</summary>"
       "<table class=\"detail\"><thead><tr><th>method</th><th>stride</th><th>sequence</th>"
       "<th>frames</th><th>truth</th><th>TP</th><th>FP</th><th>precision</th><th>recall</th>"
       "<th>F1</th><th>centre-in-box recall</th><th>mean IoU of TP</th><th>absent</th>"
       "<th>FP on absent</th>";
  for (int b = 0; b < kNumScaleBins; ++b) s << "<th>R scale " << ScaleBinLabel(b) << "</th>";
  s << "<th>views</th><th>ms / frame</th><th>CPU ms / frame</th><th>notes</th></tr></thead><tbody>";
  auto row = [&](const RunGroup& g, const std::string& seq, const Counts& c,
                 const std::string& views, double ms, double cpu_ms, const std::string& notes,
                 bool overall) {
    const Rates r = ComputeRates(c);
    s << "<tr" << (overall ? " class=\"overall\"" : "") << "><td>" << Escape(g.method)
      << "</td><td>" << g.stride << "</td><td>" << Escape(seq) << "</td><td>" << c.frames
      << "</td><td>" << c.truth << "</td><td>" << c.tp << "</td><td>" << c.fp << "</td><td>"
      << Fixed(r.precision, 3) << "</td><td>" << Fixed(r.recall, 3) << "</td><td>" << Fixed(r.f1, 3)
      << "</td><td>" << Fixed(r.centre_recall, 3) << "</td><td>" << Fixed(r.mean_iou, 3)
      << "</td><td>" << c.absent_frames << "</td><td>" << c.fp_on_absent << "</td>";
    for (int b = 0; b < kNumScaleBins; ++b) {
      s << "<td>" << Fixed(r.bin_recall[b]) << " <span class=\"dim\">(" << c.bin_truth[b]
        << ")</span></td>";
    }
    s << "<td>" << views << "</td><td>" << Fixed(ms, 1) << "</td><td>" << Fixed(cpu_ms, 1)
      << "</td><td class=\"notes\">" << Escape(notes) << "</td></tr>";
  };
  for (const RunGroup& g : groups) {
    for (const SequenceRun* r : g.runs) {
      const auto series = ViewSeries(*r);
      std::string views = "&ndash;";
      if (!series.empty()) views = std::to_string(series.back()[1].get<int>());
      std::string notes;
      if (!r->teach_error.empty()) notes += "teach failed: " + r->teach_error + ". ";
      if (r->detect_errors) notes += std::to_string(r->detect_errors) + " detect errors. ";
      for (const std::string& e : r->errors) notes += e + ". ";
      row(g, r->sequence, r->counts, views, r->ms_per_frame(), r->cpu_ms_per_frame(), notes, false);
    }
    if (g.runs.size() > 1) {
      const double n = static_cast<double>(std::max<int64_t>(g.frames_timed, 1));
      row(g, "overall", g.overall, "", g.detect_ms_total / n, g.detect_cpu_ms_total / n, "", true);
    }
  }
  s << "</tbody></table><p class=\"note\">R scale: recall on the frames whose ground-truth "
       "linear size sqrt(w&middot;h) relative to the teach box's falls in the bin (number of such "
       "frames in brackets). ms / frame: wall time of the method's call alone (no decoding); CPU "
       "ms / frame: the CPU time of the calling thread in it (robust to a busy machine; exact with "
       "--jobs &gt; 1, where OpenCV runs single-threaded).</p></details>";
  return s.str();
}

std::string ScalePlots(const EvalConfig& config, const std::vector<RunGroup>& groups) {
  std::ostringstream s;
  s << "<div class=\"figs\">";
  for (int stride : config.strides) {
    Plot p;
    p.width = 560;
    p.height = 320;
    p.x_min = -0.4;
    p.x_max = kNumScaleBins - 0.6;
    p.markers = true;
    p.y_max = 1.04;
    p.x_label = "scale change (ground-truth size / teach size), truth frames in brackets";
    p.y_label = "recall";
    for (int i = 0; i <= 5; ++i) p.y_ticks.push_back({i / 5.0, Fixed(i / 5.0, 1)});
    std::string legend;
    bool any = false;
    for (const RunGroup& g : groups) {
      if (g.stride != stride) continue;
      if (p.x_ticks.empty()) {
        for (int b = 0; b < kNumScaleBins; ++b) {
          p.x_ticks.push_back({b, std::string(ScaleBinLabel(b)) + " (" +
                                      std::to_string(g.overall.bin_truth[b]) + ")"});
        }
      }
      Series series;
      series.colour = MethodColour(MethodIndex(config, g.method));
      series.title = g.method;
      const Rates r = ComputeRates(g.overall);
      for (int b = 0; b < kNumScaleBins; ++b) series.points.push_back({b, r.bin_recall[b]});
      if (g.overall.truth > 0) any = true;
      p.series.push_back(series);
      legend += LegendItem(series.colour, false, g.method);
    }
    if (!any) continue;
    s << "<figure><figcaption>Recall against scale change, all sequences, "
      << (stride == 1 ? std::string("every frame") : "stride " + std::to_string(stride))
      << "</figcaption>" << RenderPlot(p) << "<div class=\"legend\">" << legend
      << "</div></figure>";
  }
  s << "</div>";
  return s.str();
}

std::string ViewPlots(const EvalConfig& config, const std::vector<RunGroup>& groups,
                      const std::vector<Sequence>& sequences) {
  std::ostringstream s;
  bool any_engine = false;
  for (const RunGroup& g : groups) any_engine |= g.kind == "reacq" || g.kind == "single-view";
  if (!any_engine) {
    return "<p class=\"note\">No engine method (reacq, single-view) in this run: no model, no "
           "views.</p>";
  }
  std::string legend;
  for (const RunGroup& g : groups) {
    if (g.kind != "reacq" && g.kind != "single-view") continue;
    legend += LegendItem(MethodColour(MethodIndex(config, g.method)), g.stride != 1,
                         g.method + " stride " + std::to_string(g.stride));
  }
  s << "<div class=\"legend\">" << legend
    << LegendItem("#d9d9d9", false, "grey band: object absent") << "</div><div class=\"figs\">";
  for (const std::string& name : SequenceNames(groups)) {
    const Sequence* seq = FindSequence(sequences, name);
    if (!seq) continue;
    Plot p;
    p.width = 420;
    p.height = 220;
    const int last =
        config.max_frames > 0 ? std::min(config.max_frames, seq->num_frames()) : seq->num_frames();
    p.x_min = seq->teach_frame;
    p.x_max = std::max(last, seq->teach_frame + 1);
    p.x_label = "frame";
    p.y_label = "views in the model";
    int max_views = 1;
    std::string failed;
    for (const RunGroup& g : groups) {
      if (g.kind != "reacq" && g.kind != "single-view") continue;
      const SequenceRun* r = FindRun(g, name);
      if (!r) continue;
      if (!r->teach_error.empty()) {
        failed += (failed.empty() ? "" : ", ") + g.method + " s" + std::to_string(g.stride);
      }
      Series series;
      series.colour = MethodColour(MethodIndex(config, g.method));
      series.dashed = g.stride != 1;
      series.step = true;
      series.title = g.method + " stride " + std::to_string(g.stride);
      if (r->views_after_teach >= 0) {
        series.points.push_back({seq->teach_frame, static_cast<double>(r->views_after_teach)});
      }
      for (const FrameRecord& f : r->frames) {
        if (f.num_views < 0) continue;
        series.points.push_back({f.frame, static_cast<double>(f.num_views)});
        max_views = std::max(max_views, f.num_views);
      }
      p.series.push_back(series);
    }
    // Absent frames as grey bands.
    int start = -1;
    for (int f = seq->teach_frame; f <= last + 1; ++f) {
      const bool absent = f <= last && !seq->truth[f - 1];
      if (absent && start < 0) start = f;
      if (!absent && start >= 0) {
        p.bands.push_back({start - 0.5, f - 0.5});
        start = -1;
      }
    }
    p.y_min = 0;
    p.y_max = max_views + 1;
    const int y_step = std::max(1, (max_views + 1) / 5);
    for (int v = 0; v <= max_views + 1; v += y_step) p.y_ticks.push_back({v, std::to_string(v)});
    const int span = last - seq->teach_frame;
    int x_step = 1;
    for (int candidate : {1, 2, 5, 10, 20, 50, 100, 200, 250, 500, 1000}) {
      x_step = candidate;
      if (span / candidate <= 6) break;
    }
    for (int x = 0; x <= last; x += x_step) {
      if (x >= seq->teach_frame) p.x_ticks.push_back({x, std::to_string(x)});
    }
    s << "<figure><figcaption>" << Escape(name);
    if (!failed.empty()) {
      s << " <span class=\"warn-text\">teach failed (" << Escape(failed) << "): no model</span>";
    }
    s << "</figcaption>" << RenderPlot(p) << "</figure>";
  }
  s << "</div>";
  return s.str();
}

// Per frame, where each engine run's result came from: one strip per run, a cell per evaluated
// frame (reacquired = verified, tracked = reported from the track only, bridged = tracked by the
// appearance bridge), ticks where a view was
// added (red tick: its region missed the truth).
std::string SourceStrips(const std::vector<RunGroup>& groups, const std::vector<Sequence>& sequences) {
  std::ostringstream s;
  s << "<div class=\"legend\">" << LegendItem("#2ca02c", false, "reacquired, correct")
    << LegendItem("#1f77b4", false, "tracked, correct") << LegendItem("#d62728", false, "reacquired, false")
    << LegendItem("#ff7f0e", false, "tracked, false")
    << LegendItem("#9467bd", false, "bridged, correct")
    << LegendItem("#8c564b", false, "bridged, false") << LegendItem("#cccccc", false, "missed")
    << LegendItem("#000000", false, "tick: view added") << "</div>";
  for (const std::string& name : SequenceNames(groups)) {
    const Sequence* seq = FindSequence(sequences, name);
    if (!seq) continue;
    std::vector<std::pair<const RunGroup*, const SequenceRun*>> rows;
    for (const RunGroup& g : groups) {
      if (g.kind != "reacq" && g.kind != "single-view") continue;
      if (const SequenceRun* r = FindRun(g, name)) rows.push_back({&g, r});
    }
    if (rows.empty()) continue;
    const double label_w = 230, w = 640, row_h = 14;
    const double first = seq->teach_frame, last = std::max(seq->num_frames(), seq->teach_frame + 1);
    auto X = [&](double f) { return label_w + (f - first) / (last - first + 1) * w; };
    s << "<figure><figcaption>" << Escape(name) << "</figcaption><svg xmlns=\"http://www.w3.org/2000/svg\" width=\""
      << label_w + w + 10 << "\" height=\"" << rows.size() * (row_h + 6) + 4 << "\">";
    for (size_t i = 0; i < rows.size(); ++i) {
      const RunGroup& g = *rows[i].first;
      const SequenceRun& r = *rows[i].second;
      const double y = 4 + i * (row_h + 6);
      s << "<text x=\"0\" y=\"" << Num(y + row_h - 3) << "\" class=\"tick\">" << Escape(g.method)
        << " s" << g.stride << "</text>";
      s << "<rect x=\"" << Num(label_w) << "\" y=\"" << Num(y) << "\" width=\"" << Num(w)
        << "\" height=\"" << Num(row_h) << "\" fill=\"#fafafa\" stroke=\"#ddd\"/>";
      const double cell = std::max(1.0, w / (last - first + 1) * r.stride);
      for (const FrameRecord& f : r.frames) {
        std::string colour;
        const bool hit =
            f.outcome == FrameOutcome::kHit || f.outcome == FrameOutcome::kHitAndFalse;
        if (!f.detections.empty()) {
          const bool tracked = f.detections[0].source == "tracked";
          if (tracked && f.detections[0].bridged) {
            colour = hit ? "#9467bd" : "#8c564b";
          } else {
            colour = hit ? (tracked ? "#1f77b4" : "#2ca02c") : (tracked ? "#ff7f0e" : "#d62728");
          }
        } else if (f.outcome == FrameOutcome::kMiss) {
          colour = "#cccccc";
        }
        if (!colour.empty()) {
          s << "<rect x=\"" << Num(X(f.frame)) << "\" y=\"" << Num(y) << "\" width=\"" << Num(cell)
            << "\" height=\"" << Num(row_h) << "\" fill=\"" << colour << "\"/>";
        }
        for (size_t k = 0; k < f.views_added.size(); ++k) {
          const bool off = k < f.views_added_iou.size() && f.views_added_iou[k] < 0.5;
          s << "<line x1=\"" << Num(X(f.frame)) << "\" x2=\"" << Num(X(f.frame)) << "\" y1=\""
            << Num(y - 3) << "\" y2=\"" << Num(y + row_h + 2) << "\" stroke=\""
            << (off ? "#d62728" : "#000") << "\" stroke-width=\"1.5\"><title>frame " << f.frame
            << ": view added" << (f.views_added[k].guided ? " (guided)" : "") << "</title></line>";
        }
      }
    }
    s << "</svg></figure>";
  }
  return s.str();
}

// Draws ground truth (green) and the reported regions (red) on a thumbnail of the frame.
std::string Thumbnail(const Sequence& seq, int frame, const std::vector<std::vector<Point>>& red) {
  auto image = ReadFrame(seq, frame);
  if (!image.ok()) return "";
  const double scale = static_cast<double>(kThumbWidthPx) / image->cols;
  cv::Mat thumb;
  cv::resize(*image, thumb, cv::Size(), scale, scale, cv::INTER_AREA);
  auto draw = [&](const std::vector<Point>& polygon, const cv::Scalar& colour, int thickness) {
    if (polygon.size() < 2) return;
    std::vector<cv::Point> pts;
    // Sub-pixel drawing (shift 4) so that small boxes keep their shape.
    for (const Point& p : polygon) {
      pts.emplace_back(cvRound(p.x * scale * 16), cvRound(p.y * scale * 16));
    }
    cv::polylines(thumb, pts, true, colour, thickness, cv::LINE_AA, 4);
  };
  std::vector<Point> truth;
  if (static_cast<int>(seq.truth_polygons.size()) >= frame &&
      !seq.truth_polygons[frame - 1].empty()) {
    truth = seq.truth_polygons[frame - 1];
  } else if (seq.truth[frame - 1]) {
    const Box& b = *seq.truth[frame - 1];
    truth = {{b.x, b.y}, {b.x + b.w, b.y}, {b.x + b.w, b.y + b.h}, {b.x, b.y + b.h}};
  }
  // The reported region first and wider, the ground truth over it, so that both show on a hit.
  for (const auto& polygon : red) draw(polygon, cv::Scalar(30, 30, 230), 3);
  draw(truth, cv::Scalar(40, 210, 40), 1);
  std::vector<unsigned char> jpeg;
  cv::imencode(".jpg", thumb, jpeg, {cv::IMWRITE_JPEG_QUALITY, 78});
  return "data:image/jpeg;base64," + Base64(jpeg);
}

std::string OutcomeClass(FrameOutcome o) {
  switch (o) {
    case FrameOutcome::kHit:
      return "tp";
    case FrameOutcome::kMiss:
      return "miss";
    case FrameOutcome::kWrongPlace:
    case FrameOutcome::kFalseOnAbsent:
    case FrameOutcome::kHitAndFalse:
      return "fp";
    case FrameOutcome::kCorrectReject:
      return "tn";
  }
  return "";
}

std::string Strip(const Sequence& seq, const SequenceRun& run, int count, bool with_teach) {
  std::ostringstream s;
  s << "<div class=\"strip\">";
  if (with_teach) {
    const std::string uri = Thumbnail(seq, seq.teach_frame, {seq.teach_polygon});
    if (!uri.empty()) {
      s << "<div class=\"thumb\"><img src=\"" << uri << "\" alt=\"teach frame\"><div "
        << "class=\"cap teach\">#" << seq.teach_frame << " &middot; teach gesture</div></div>";
    }
  }
  for (size_t i : SelectStripFrames(run, count)) {
    const FrameRecord& f = run.frames[i];
    std::vector<std::vector<Point>> red;
    for (const MethodDetection& d : f.detections) red.push_back(d.polygon);
    const std::string uri = Thumbnail(seq, f.frame, red);
    if (uri.empty()) continue;
    std::string detail;
    if (!f.detections.empty()) {
      detail = " &middot; IoU " + Fixed(f.best_iou);
      if (run.kind != "csrt" && run.kind != "kcf" && run.kind != "tld" &&
          run.kind != "medianflow" && run.kind != "oracle") {
        detail += " &middot; c " + Fixed(f.detections[0].confidence);
      }
    }
    if (f.num_views >= 0) detail += " &middot; " + std::to_string(f.num_views) + "v";
    s << "<div class=\"thumb\"><img src=\"" << uri << "\" alt=\"frame " << f.frame
      << "\"><div class=\"cap " << OutcomeClass(f.outcome) << "\">#" << f.frame << " &middot; "
      << Escape(FrameOutcomeName(f.outcome)) << detail << "</div></div>";
  }
  s << "</div>";
  return s.str();
}

std::string Strips(const EvalConfig& config, const std::vector<RunGroup>& groups,
                   const std::vector<Sequence>& sequences) {
  if (config.strip_frames <= 0 || groups.empty()) return "";
  std::ostringstream s;
  const std::string& primary = groups.front().method;
  for (const std::string& name : SequenceNames(groups)) {
    const Sequence* seq = FindSequence(sequences, name);
    if (!seq) continue;
    s << "<section class=\"seq\"><h3>" << Escape(name) << " <span class=\"dim\">"
      << seq->num_frames() << " frames, teach box " << Fixed(seq->teach_box().w, 0) << "&times;"
      << Fixed(seq->teach_box().h, 0) << " px</span></h3>";
    bool first = true;
    std::ostringstream others;
    for (const RunGroup& g : groups) {
      const SequenceRun* r = FindRun(g, name);
      if (!r || r->frames.empty()) continue;
      const bool is_primary = g.method == primary;
      const Rates rates = ComputeRates(r->counts);
      std::ostringstream block;
      block << "<h4><span class=\"swatch\" style=\"background:"
            << MethodColour(MethodIndex(config, g.method)) << "\"></span>" << Escape(g.method)
            << ", stride " << g.stride << " <span class=\"dim\">F1 " << Fixed(rates.f1) << ", P "
            << Fixed(rates.precision) << ", R " << Fixed(rates.recall) << "</span></h4>"
            << Strip(*seq, *r,
                     is_primary ? config.strip_frames : std::max(1, config.strip_frames / 2),
                     is_primary && first);
      if (is_primary) {
        s << block.str();
        first = false;
      } else {
        others << block.str();
      }
    }
    if (!others.str().empty()) {
      s << "<details><summary>other methods</summary>" << others.str() << "</details>";
    }
    s << "</section>";
  }
  return s.str();
}

const char* kCss = R"CSS(
:root { --fg:#1d232b; --dim:#6b7480; --line:#dde1e6; --bg:#f6f7f9; }
* { box-sizing: border-box; }
body { margin:0; font:14px/1.45 -apple-system, "Segoe UI", Roboto, "Helvetica Neue", Arial, sans-serif;
       color:var(--fg); background:var(--bg); }
main { max-width: 1440px; margin: 0 auto; padding: 24px 32px 64px; }
header h1 { margin: 0 0 4px; font-size: 24px; }
header .meta { color: var(--dim); font-size: 13px; }
code { background:#eceff3; padding: 1px 5px; border-radius: 3px; font-size: 12px; word-break: break-all; }
h2 { margin: 36px 0 10px; font-size: 19px; border-bottom: 2px solid var(--line); padding-bottom: 4px; }
h3 { margin: 22px 0 8px; font-size: 16px; }
h4 { margin: 12px 0 6px; font-size: 14px; font-weight: 600; }
.dim { color: var(--dim); font-weight: normal; font-size: 12px; }
.note { color: var(--dim); font-size: 12px; max-width: 1000px; }
section.card, .seq { background:#fff; border:1px solid var(--line); border-radius: 8px; padding: 8px 18px 16px; margin: 14px 0; }
table { border-collapse: collapse; background:#fff; }
table.summary th, table.summary td { border: 1px solid var(--line); padding: 6px 12px; text-align: center; }
table.summary thead th { background: #eef1f5; font-weight: 600; white-space: nowrap; }
table.summary tbody th { text-align: left; font-weight: 600; white-space: nowrap; }
table.summary td { min-width: 118px; }
.f1 { font-size: 17px; font-weight: 500; }
.f1.best { font-weight: 800; text-decoration: underline; text-underline-offset: 3px; }
.pr { font-size: 11px; color: #3b434d; white-space: nowrap; }
.pr.warn { color: #b00020; font-weight: 600; }
.warn-text { color: #b00020; font-weight: 500; font-size: 12px; }
tr.overall th, tr.overall td { border-top: 2px solid #9aa3ad; }
td.na { color: #aaa; }
table.detail { font-size: 12px; margin-top: 8px; }
table.detail th, table.detail td { border: 1px solid var(--line); padding: 3px 7px; text-align: right; white-space: nowrap; }
table.detail th { background:#eef1f5; }
table.detail td:nth-child(-n+3) { text-align: left; }
table.detail td.notes { text-align: left; white-space: normal; max-width: 360px; color: #b00020; }
details > summary { cursor: pointer; color: #2b5fb3; margin: 8px 0; }
.figs { display: flex; flex-wrap: wrap; gap: 14px; }
figure { margin: 0; background: #fff; border: 1px solid var(--line); border-radius: 8px; padding: 10px 12px; }
figcaption { font-weight: 600; margin-bottom: 4px; }
svg.plot text.tick { font-size: 11px; fill: #555; }
svg.plot text.axis { font-size: 12px; fill: #333; }
.legend { margin: 6px 0; font-size: 12px; }
.legend-item { display: inline-flex; align-items: center; gap: 5px; margin-right: 14px; }
.swatch { display: inline-block; width: 10px; height: 10px; border-radius: 2px; margin-right: 6px; vertical-align: 0; }
.strip { display: flex; flex-wrap: wrap; gap: 8px; }
.thumb { width: 242px; border: 1px solid var(--line); border-radius: 4px; overflow: hidden; background: #000; }
.thumb img { display: block; width: 240px; }
.cap { font-size: 11px; padding: 3px 6px; color: #fff; background: #444; white-space: nowrap; overflow: hidden; text-overflow: ellipsis; }
.cap.tp { background: #2e7d32; } .cap.miss { background: #8d6e00; } .cap.fp { background: #c62828; }
.cap.tn { background: #546e7a; } .cap.teach { background: #37474f; }
nav { position: sticky; top: 0; background: rgba(246,247,249,0.95); padding: 8px 0; margin: 10px 0 0; border-bottom: 1px solid var(--line); z-index: 2; }
nav a { margin-right: 18px; color: #2b5fb3; text-decoration: none; font-weight: 600; }
.tables { display: flex; flex-wrap: wrap; gap: 28px; align-items: flex-start; }
.key span { display: inline-block; margin-right: 16px; }
.key i { display: inline-block; width: 22px; height: 0; border-top: 3px solid; vertical-align: middle; margin-right: 5px; }
)CSS";

}  // namespace

std::string Base64(const std::vector<unsigned char>& bytes) {
  static const char* const kChars =
      "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  out.reserve((bytes.size() + 2) / 3 * 4);
  size_t i = 0;
  for (; i + 2 < bytes.size(); i += 3) {
    const unsigned v = (bytes[i] << 16) | (bytes[i + 1] << 8) | bytes[i + 2];
    out += kChars[(v >> 18) & 63];
    out += kChars[(v >> 12) & 63];
    out += kChars[(v >> 6) & 63];
    out += kChars[v & 63];
  }
  if (i + 1 == bytes.size()) {
    const unsigned v = bytes[i] << 16;
    out += kChars[(v >> 18) & 63];
    out += kChars[(v >> 12) & 63];
    out += "==";
  } else if (i + 2 == bytes.size()) {
    const unsigned v = (bytes[i] << 16) | (bytes[i + 1] << 8);
    out += kChars[(v >> 18) & 63];
    out += kChars[(v >> 12) & 63];
    out += kChars[(v >> 6) & 63];
    out += '=';
  }
  return out;
}

std::vector<size_t> SelectStripFrames(const SequenceRun& run, int count) {
  std::vector<size_t> hits, misses, falses, rejects;
  for (size_t i = 0; i < run.frames.size(); ++i) {
    switch (run.frames[i].outcome) {
      case FrameOutcome::kHit:
        hits.push_back(i);
        break;
      case FrameOutcome::kMiss:
        misses.push_back(i);
        break;
      case FrameOutcome::kWrongPlace:
      case FrameOutcome::kFalseOnAbsent:
      case FrameOutcome::kHitAndFalse:
        falses.push_back(i);
        break;
      case FrameOutcome::kCorrectReject:
        rejects.push_back(i);
        break;
    }
  }
  if (count <= 0) return {};
  // Quotas: a quarter misses, a quarter false positives, one correct rejection when the object
  // is ever absent, the rest true positives; a category short of its quota gives it to the
  // others.
  const int quarter = std::max(1, count / 4);
  int n_miss = std::min<int>(quarter, static_cast<int>(misses.size()));
  int n_false = std::min<int>(quarter, static_cast<int>(falses.size()));
  int n_reject = std::min<int>(count >= 6 ? 1 : 0, static_cast<int>(rejects.size()));
  int n_hit = std::min<int>(count - n_miss - n_false - n_reject, static_cast<int>(hits.size()));
  int left = count - n_miss - n_false - n_reject - n_hit;
  while (left > 0) {
    const int before = left;
    if (left > 0 && n_false < static_cast<int>(falses.size())) {
      ++n_false;
      --left;
    }
    if (left > 0 && n_miss < static_cast<int>(misses.size())) {
      ++n_miss;
      --left;
    }
    if (left > 0 && n_reject < static_cast<int>(rejects.size())) {
      ++n_reject;
      --left;
    }
    if (left == before) break;
  }
  std::vector<size_t> chosen;
  auto spread = [&](const std::vector<size_t>& from, int n) {
    for (int k = 0; k < n; ++k) {
      chosen.push_back(from[static_cast<size_t>((k + 0.5) * from.size() / n)]);
    }
  };
  spread(hits, n_hit);
  spread(misses, n_miss);
  spread(falses, n_false);
  spread(rejects, n_reject);
  std::sort(chosen.begin(), chosen.end());
  chosen.erase(std::unique(chosen.begin(), chosen.end()), chosen.end());
  return chosen;
}

std::string RenderReport(const EvalConfig& config, const std::vector<RunGroup>& groups,
                         const std::vector<Sequence>& sequences, double wall_s,
                         const std::string& site_table) {
  std::ostringstream html;
  const std::time_t now = std::time(nullptr);
  char date[64];
  std::strftime(date, sizeof(date), "%Y-%m-%d %H:%M", std::localtime(&now));
  html << "<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">"
       << "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
       << "<title>reacq-eval report</title><style>" << kCss << "</style></head><body><main>";
  html << "<header><h1>Reacquisition evaluation</h1><div class=\"meta\">" << date << " &middot; "
       << sequences.size() << " sequence(s) &middot; " << config.methods.size()
       << " method(s) &middot; preset <b>" << Escape(config.preset) << "</b> &middot; wall time "
       << Fixed(wall_s, 1) << " s &middot; " << config.jobs << " job(s) &middot; source "
       << REACQ_EVAL_GIT;
  if (config.max_frames > 0) html << " &middot; first " << config.max_frames << " frames";
  html << "</div><p><code>" << Escape(config.command_line) << "</code></p>";
  // Options differing from the product's defaults, per engine method.
  const EngineOptions defaults = EngineOptions::Defaults();
  for (const MethodSpec& m : config.methods) {
    if (!m.is_engine()) continue;
    std::string diff;
    for (const OptionInfo& info : DescribeOptions()) {
      auto mine = GetOption(m.engine, info.name);
      auto base = GetOption(defaults, info.name);
      if (mine.ok() && base.ok() && *mine != *base) {
        diff += (diff.empty() ? "" : ", ") + info.name + "=" + *mine;
      }
    }
    html << "<div class=\"meta\"><b>" << Escape(m.label) << "</b>: "
         << (diff.empty() ? std::string("the product's default options")
                          : "options differing from the defaults: " + Escape(diff))
         << "</div>";
  }
  html << "</header>";

  html << "<nav><a href=\"#summary\">Summary</a><a href=\"#scale\">Recall vs scale</a><a "
          "href=\"#views\">Views over time</a><a href=\"#sources\">Reacquired or tracked</a>"
       << (config.strip_frames > 0 ? "<a href=\"#frames\">Annotated frames</a>" : "") << "</nav>";
  html << "<h2 id=\"summary\">Summary</h2>" << SummaryTables(config, groups) << DetailTable(groups);
  if (!site_table.empty()) {
    html << "<h2 id=\"site\">Site protocol</h2><p class=\"note\">Each sequence against one "
            "database of every listed sequence's object plus the distractors, side by side with "
            "its one-object figures of the same run.</p><pre>"
         << Escape(site_table) << "</pre>";
  }
  html << "<h2 id=\"scale\">Recall against scale change</h2>"
          "<p class=\"note\">Scale change: linear size of the ground-truth box relative to the "
          "teach box, binned (paper Fig. 7, Fig. 11).</p>"
       << ScalePlots(config, groups);
  html << "<h2 id=\"views\">Views in the model over time</h2>"
          "<p class=\"note\">Number of views of the object's model after each evaluated frame "
          "(paper Fig. 8); single-view stays at 1 by construction.</p>"
       << ViewPlots(config, groups, sequences);
  html << "<h2 id=\"sources\">Reacquired or tracked, per frame</h2>"
          "<p class=\"note\">Each evaluated frame of each engine run: verified by reacquisition "
          "(global or guided matching) or reported from the short-term track only (bridged: by "
          "the track's appearance bridge, its appearance no longer matching); ticks mark "
          "the frames where a view was added.</p>"
       << SourceStrips(groups, sequences);
  if (config.strip_frames > 0) {
    html << "<h2 id=\"frames\">Annotated frames</h2><p class=\"key\"><span><i "
            "style=\"border-color:#e61e1e\">"
            "</i>reported region (reconstituted gesture)</span><span><i style=\"border-color:"
            "#28c828\"></i>ground truth</span><span>captions: TP, miss, FP (wrong place or on "
            "a frame where the object is absent), IoU, confidence c, views v</span></p>"
         << Strips(config, groups, sequences);
  }
  html << "</main></body></html>\n";
  return html.str();
}

Status WriteReport(const std::string& path, const EvalConfig& config,
                   const std::vector<RunGroup>& groups, const std::vector<Sequence>& sequences,
                   double wall_s, const std::string& site_table) {
  const std::string html = RenderReport(config, groups, sequences, wall_s, site_table);
  std::ofstream out(path, std::ios::binary);
  if (!out) return InvalidArgument("cannot write " + path);
  out << html;
  out.flush();
  if (!out) return Internal("error while writing " + path);
  return Status::Ok();
}

}  // namespace reacq::eval
