#include "tests/eval/run.h"

#include <time.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <fstream>
#include <opencv2/core.hpp>
#include <sstream>

namespace reacq::eval {
namespace {

using Clock = std::chrono::steady_clock;

double ThreadCpuMs() {
  timespec ts{};
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec / 1e6;
}

double MsSince(Clock::time_point start) {
  return std::chrono::duration<double, std::milli>(Clock::now() - start).count();
}

}  // namespace

namespace {

SequenceRun Run(Method* shared, const Sequence& sequence, const MethodSpec& method, int stride,
                int max_frames, const std::function<void()>& on_frame,
                const std::atomic<bool>* cancel, SequenceRun* revisit) {
  const auto wall_start = Clock::now();
  SequenceRun run;
  run.sequence = sequence.name;
  run.method = method.label;
  run.kind = method.kind;
  run.stride = stride;
  const std::vector<int> frames = EvaluatedFrames(sequence, stride, max_frames);
  run.planned_frames = static_cast<int>(frames.size());
  const double teach_size = LinearSize(sequence.teach_box());

  // OpenCV's thread-local default generator starts every run where a fresh thread starts it, so
  // that no run depends on the runs its worker thread did before (see also TrackerMethod::Teach).
  cv::theRNG() = cv::RNG();
  std::unique_ptr<Method> owned;
  Method* impl = nullptr;
  if (shared != nullptr) {
    impl = shared;
    run.views_after_teach = shared->num_views();
  } else if (auto created = CreateMethod(method); !created.ok()) {
    run.teach_error = created.status().ToString();
  } else {
    owned = std::move(created).value();
    impl = owned.get();
    auto teach_image = ReadFrame(sequence, sequence.teach_frame);
    if (!teach_image.ok()) {
      run.errors.push_back(teach_image.status().ToString());
      run.aborted = true;
      run.wall_s = MsSince(wall_start) / 1000.0;
      return run;
    }
    TeachInput teach;
    teach.image = &*teach_image;
    teach.polygon = sequence.teach_polygon;
    teach.name = sequence.name;
    teach.timestamp_ns = NominalTimestampNs(sequence.teach_frame);
    const auto start = Clock::now();
    const Status taught = impl->Teach(teach);
    run.teach_ms = MsSince(start);
    if (!taught.ok()) {
      run.teach_error = taught.ToString();
      owned.reset();
      impl = nullptr;
    } else {
      run.views_after_teach = impl->num_views();
    }
  }

  auto pass = [&](SequenceRun& target, const std::vector<int>& list) {
  for (int f : list) {
    if (cancel && cancel->load()) {
      target.aborted = true;
      target.errors.push_back("cancelled");
      break;
    }
    auto image = ReadFrame(sequence, f);
    if (!image.ok()) {
      target.errors.push_back(image.status().ToString());
      target.aborted = true;
      break;
    }
    FrameRecord record;
    record.frame = f;
    if (impl) {
      FrameInput input;
      input.image = &*image;
      input.frame = f;
      input.timestamp_ns = NominalTimestampNs(f);
      input.truth = sequence.truth[f - 1];
      const double cpu_start = ThreadCpuMs();
      const auto start = Clock::now();
      auto step = impl->Detect(input);
      record.ms = MsSince(start);
      target.detect_cpu_ms_total += ThreadCpuMs() - cpu_start;
      if (step.ok()) {
        record.detections = std::move(step->detections);
        record.num_views = step->num_views;
        record.num_frame_features = step->num_frame_features;
        record.extract_ms = step->extract_ms;
        record.match_ms = step->match_ms;
        record.track_ms = step->track_ms;
        record.track_end = step->track_end;
        record.track_state = step->track_state;
        record.views_added = std::move(step->views_added);
        record.cross_detections = step->cross_detections;
        record.cross = std::move(step->cross);
        record.overlaps_resolved = step->overlaps_resolved;
        target.cross_detections += step->cross_detections;
        target.overlaps_resolved += step->overlaps_resolved;
      } else {
        ++target.detect_errors;
        if (target.errors.size() < 20) {
          target.errors.push_back("frame " + std::to_string(f) + ": " + step.status().ToString());
        }
      }
    }
    for (const MethodDetection& d : record.detections) {
      record.boxes.push_back({BoundingBoxOf(d.polygon), d.confidence});
    }
    const std::optional<Box>& truth = sequence.truth[f - 1];
    record.outcome = AccumulateFrame(record.boxes, truth, teach_size, &target.counts);
    if (truth) {
      for (const ScoredBox& b : record.boxes) {
        record.best_iou = std::max(record.best_iou, BoxIoU(b.box, *truth));
      }
    }
    if (!record.detections.empty()) {
      const bool tracked = record.detections[0].source == "tracked";
      const bool hit = record.outcome == FrameOutcome::kHit ||
                       record.outcome == FrameOutcome::kHitAndFalse;
      (tracked ? (hit ? target.sources.tracked_tp : target.sources.tracked_fp)
               : (hit ? target.sources.reacquired_tp : target.sources.reacquired_fp))++;
      if (tracked && record.detections[0].bridged) {
        (hit ? target.sources.bridged_tp : target.sources.bridged_fp)++;
      }
    }
    for (const AddedView& v : record.views_added) {
      const double iou = truth ? BoxIoU(BoundingBoxOf(v.polygon), *truth) : 0.0;
      record.views_added_iou.push_back(iou);
      ++target.sources.views_added;
      if (v.guided) ++target.sources.views_added_guided;
      if (iou < 0.5) {
        ++target.sources.views_added_off;
        if (v.guided) ++target.sources.views_added_off_guided;
      }
    }
    target.detect_ms_total += record.ms;
    target.frames.push_back(std::move(record));
    if (on_frame) on_frame();
  }
  };
  pass(run, frames);
  run.wall_s = MsSince(wall_start) / 1000.0;
  if (revisit != nullptr && impl && impl->CanRevisit() && !run.aborted) {
    SequenceRun& r = *revisit;
    r.sequence = run.sequence;
    r.method = RevisitLabel(method.label, stride);
    r.kind = run.kind;
    r.stride = 10;
    r.views_after_teach = run.frames.empty() ? run.views_after_teach : run.frames.back().num_views;
    const std::vector<int> revisit_frames = EvaluatedFrames(sequence, 10, max_frames);
    r.planned_frames = static_cast<int>(revisit_frames.size());
    const auto revisit_start = Clock::now();
    const Status begun = impl->BeginRevisit();
    if (!begun.ok()) {
      r.teach_error = begun.ToString();
    } else {
      pass(r, revisit_frames);
    }
    r.wall_s = MsSince(revisit_start) / 1000.0;
  }
  return run;
}

}  // namespace

SequenceRun RunSequence(const Sequence& sequence, const MethodSpec& method, int stride,
                        int max_frames, const std::function<void()>& on_frame,
                        const std::atomic<bool>* cancel, SequenceRun* revisit) {
  return Run(nullptr, sequence, method, stride, max_frames, on_frame, cancel, revisit);
}

SequenceRun RunSequenceWith(Method* method, const Sequence& sequence, const MethodSpec& spec,
                            int stride, int max_frames, const std::function<void()>& on_frame,
                            const std::atomic<bool>* cancel) {
  return Run(method, sequence, spec, stride, max_frames, on_frame, cancel, nullptr);
}

std::string RevisitLabel(const std::string& method_label, int stride) {
  return stride == 1 ? method_label + "@revisit"
                     : method_label + "@revisit-s" + std::to_string(stride);
}

namespace {

// "x1 y1 x2 y2 ...", 2 decimals: the polygon column of the CSVs.
std::string PolygonText(const std::vector<Point>& polygon) {
  std::string text;
  char buf[64];
  for (size_t k = 0; k < polygon.size(); ++k) {
    std::snprintf(buf, sizeof(buf), "%s%.2f %.2f", k ? " " : "", polygon[k].x, polygon[k].y);
    text += buf;
  }
  return text;
}

}  // namespace

Status WriteDetectionsCsv(const SequenceRun& run, const std::string& path) {
  std::ofstream out(path);
  if (!out) return InvalidArgument("cannot write " + path);
  out << "frame,object,confidence,x,y,w,h,polygon,source\n";
  char buf[256];
  for (const FrameRecord& record : run.frames) {
    for (size_t i = 0; i < record.detections.size(); ++i) {
      const MethodDetection& d = record.detections[i];
      const Box& b = record.boxes[i].box;
      std::snprintf(buf, sizeof(buf), "%d,%s,%.6g,%.2f,%.2f,%.2f,%.2f,", record.frame,
                    run.sequence.c_str(), d.confidence, b.x, b.y, b.w, b.h);
      out << buf;
      out << PolygonText(d.polygon);
      out << "," << d.source << "\n";
    }
  }
  out.flush();
  if (!out) return Internal("error while writing " + path);
  return Status::Ok();
}

Status WriteCrossCsv(const SequenceRun& run, const Sequence& sequence, const std::string& path) {
  std::ofstream out(path);
  if (!out) return InvalidArgument("cannot write " + path);
  out << "frame,object,confidence,x,y,w,h,polygon,source,inliers,matches,view,truth_iou,guided,"
         "anisotropy,bridged\n";
  char buf[256];
  for (const FrameRecord& record : run.frames) {
    const std::optional<Box>& truth = sequence.truth[record.frame - 1];
    for (const MethodDetection& d : record.cross) {
      const Box b = BoundingBoxOf(d.polygon);
      std::snprintf(buf, sizeof(buf), "%d,%s,%.6g,%.2f,%.2f,%.2f,%.2f,", record.frame,
                    d.object.c_str(), d.confidence, b.x, b.y, b.w, b.h);
      out << buf;
      out << PolygonText(d.polygon);
      out << "," << d.source << "," << d.num_inliers << "," << d.num_matches << ","
          << d.view_index << ",";
      if (truth) {
        std::snprintf(buf, sizeof(buf), "%.4f", BoxIoU(b, *truth));
        out << buf;
      }
      out << "," << (d.source.empty() ? "" : d.guided ? "1" : "0") << ",";
      if (d.anisotropy >= 0) {
        std::snprintf(buf, sizeof(buf), "%.3f", d.anisotropy);
        out << buf;
      }
      out << "," << (d.source == "tracked" ? (d.bridged ? "1" : "0") : "") << "\n";
    }
  }
  out.flush();
  if (!out) return Internal("error while writing " + path);
  return Status::Ok();
}

Status WriteFramesCsv(const SequenceRun& run, const Sequence& sequence, const std::string& path) {
  std::ofstream out(path);
  if (!out) return InvalidArgument("cannot write " + path);
  out << "frame,truth_x,truth_y,truth_w,truth_h,outcome,detections,best_iou,confidence,views,ms,"
         "inliers,matches,view,features,extract_ms,match_ms,source,track_ms,views_added,guided,anisotropy,"
         "bridged,track_end,track_state\n";
  char buf[256];
  for (const FrameRecord& record : run.frames) {
    const std::optional<Box>& truth = sequence.truth[record.frame - 1];
    out << record.frame << ",";
    if (truth) {
      std::snprintf(buf, sizeof(buf), "%.2f,%.2f,%.2f,%.2f,", truth->x, truth->y, truth->w,
                    truth->h);
      out << buf;
    } else {
      out << ",,,,";
    }
    const MethodDetection* best = nullptr;
    for (const MethodDetection& d : record.detections) {
      if (!best || d.confidence > best->confidence) best = &d;
    }
    std::snprintf(buf, sizeof(buf), "%s,%zu,%.4f,", FrameOutcomeName(record.outcome),
                  record.detections.size(), record.best_iou);
    out << buf;
    if (best) {
      std::snprintf(buf, sizeof(buf), "%.4g", best->confidence);
      out << buf;
    }
    std::snprintf(buf, sizeof(buf), ",%d,%.2f,", record.num_views, record.ms);
    out << buf;
    // Empty where unknown (no detection, or a method that does not say).
    auto optional_int = [&](int v) { return v >= 0 ? std::to_string(v) : std::string(); };
    auto optional_ms = [&](double v) {
      if (v < 0) return std::string();
      std::snprintf(buf, sizeof(buf), "%.2f", v);
      return std::string(buf);
    };
    out << optional_int(best ? best->num_inliers : -1) << ","
        << optional_int(best ? best->num_matches : -1) << ","
        << optional_int(best ? best->view_index : -1) << ","
        << optional_int(record.num_frame_features) << "," << optional_ms(record.extract_ms) << ","
        << optional_ms(record.match_ms) << "," << (best ? best->source : std::string()) << ","
        << optional_ms(record.track_ms) << ",";
    for (size_t i = 0; i < record.views_added.size(); ++i) {
      out << (i ? " " : "") << "+" << (record.views_added[i].guided ? "g" : "")
          << (record.views_added_iou[i] < 0.5 ? "!" : "");
    }
    // Empty for a method that does not say (no engine source).
    out << "," << (best && !best->source.empty() ? std::to_string(best->guided ? 1 : 0) : "")
        << ",";
    if (best && best->anisotropy >= 0) {
      std::snprintf(buf, sizeof(buf), "%.3f", best->anisotropy);
      out << buf;
    }
    out << "," << (best && best->source == "tracked" ? (best->bridged ? "1" : "0") : "") << ","
        << record.track_end << "," << record.track_state << "\n";
  }
  out.flush();
  if (!out) return Internal("error while writing " + path);
  return Status::Ok();
}

}  // namespace reacq::eval
