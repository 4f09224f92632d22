#include "tests/eval/sequence.h"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <sstream>

#include "core/common/numbers.h"

namespace reacq::eval {
namespace {

namespace fs = std::filesystem;

std::string Where(const std::string& path, int line) {
  return path + ":" + std::to_string(line) + ": ";
}

// Splits on commas and whitespace.
std::vector<std::string> Tokens(const std::string& line) {
  std::vector<std::string> out;
  std::string cur;
  for (char ch : line) {
    if (ch == ',' || std::isspace(static_cast<unsigned char>(ch))) {
      if (!cur.empty()) out.push_back(cur);
      cur.clear();
    } else {
      cur += ch;
    }
  }
  if (!cur.empty()) out.push_back(cur);
  return out;
}

bool IsNan(const std::string& token) {
  std::string lower = token;
  std::transform(lower.begin(), lower.end(), lower.begin(),
                 [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
  return lower == "nan" || lower == "-nan" || lower == "+nan";
}

// The lines of a text file, without a trailing empty line; NOT_FOUND when missing.
StatusOr<std::vector<std::string>> ReadLines(const std::string& path) {
  std::ifstream in(path);
  if (!in) {
    return fs::exists(path) ? InvalidArgument("cannot read " + path)
                            : NotFound(path + " does not exist");
  }
  std::vector<std::string> lines;
  std::string line;
  while (std::getline(in, line)) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    lines.push_back(line);
  }
  while (!lines.empty() && Tokens(lines.back()).empty()) lines.pop_back();
  return lines;
}

std::string FrameName(int frame, const std::string& ext) {
  char buf[32];
  std::snprintf(buf, sizeof(buf), "%06d", frame);
  return std::string(buf) + ext;
}

Status CheckLineCount(const std::string& path, size_t num_lines, const std::string& frames_dir,
                      int num_frames, const std::string& ext) {
  if (static_cast<int>(num_lines) == num_frames) return Status::Ok();
  const std::string range =
      num_frames > 0 ? " (" + FrameName(1, ext) + " .. " + FrameName(num_frames, ext) + ")" : "";
  std::ostringstream msg;
  msg << path << ": " << num_lines << " lines for " << num_frames << " frames in " << frames_dir
      << range << "; ";
  if (static_cast<int>(num_lines) < num_frames) {
    msg << "line " << num_lines + 1 << " (frame " << num_lines + 1 << ") is missing";
  } else {
    msg << "line " << num_frames + 1 << " has no frame (" << frames_dir << "/"
        << FrameName(num_frames + 1, ext) << " does not exist)";
  }
  return InvalidArgument(msg.str());
}

StatusOr<std::optional<Box>> ParseBoxLine(const std::string& path, int line_number,
                                          const std::string& line) {
  const std::vector<std::string> tokens = Tokens(line);
  if (tokens.size() != 4) {
    return InvalidArgument(Where(path, line_number) + "expected x,y,w,h (4 numbers, or nan), got " +
                           std::to_string(tokens.size()) + " fields: '" + line + "'");
  }
  if (std::any_of(tokens.begin(), tokens.end(), IsNan)) return std::optional<Box>();
  double v[4];
  for (int i = 0; i < 4; ++i) {
    if (!ParseDouble(tokens[i], &v[i])) {
      return InvalidArgument(Where(path, line_number) + "'" + tokens[i] +
                             "' is not a number (expected x,y,w,h or nan,nan,nan,nan)");
    }
  }
  if (v[2] <= 0 || v[3] <= 0) {
    return InvalidArgument(Where(path, line_number) + "box '" + line +
                           "' has a width or height <= 0 (write nan,nan,nan,nan for absent)");
  }
  return std::optional<Box>(Box{v[0], v[1], v[2], v[3]});
}

StatusOr<std::vector<Point>> ParsePoints(const std::string& path, int line_number,
                                         const std::vector<std::string>& tokens, size_t first) {
  std::vector<Point> points;
  if ((tokens.size() - first) % 2 != 0) {
    return InvalidArgument(Where(path, line_number) + "odd number of coordinates (" +
                           std::to_string(tokens.size() - first) + "); expected x y pairs");
  }
  for (size_t i = first; i + 1 < tokens.size(); i += 2) {
    Point p;
    if (!ParseDouble(tokens[i], &p.x) || !ParseDouble(tokens[i + 1], &p.y)) {
      return InvalidArgument(Where(path, line_number) + "'" + tokens[i] + " " + tokens[i + 1] +
                             "' is not a pair of numbers");
    }
    points.push_back(p);
  }
  return points;
}

}  // namespace

StatusOr<Sequence> LoadSequence(const std::string& dir_arg) {
  std::string dir = dir_arg;
  while (dir.size() > 1 && dir.back() == '/') dir.pop_back();
  std::error_code ec;
  if (!fs::exists(dir, ec)) return NotFound("sequence folder " + dir + " does not exist");
  if (!fs::is_directory(dir, ec)) return InvalidArgument(dir + " is not a folder");
  Sequence seq;
  seq.dir = dir;
  seq.name = fs::path(dir).filename().string();
  seq.base = seq.name;

  // Frames: NNNNNN.jpg (or .png), 1-based and contiguous.
  const std::string frames_dir = dir + "/frames";
  if (!fs::is_directory(frames_dir, ec)) {
    return NotFound("sequence " + dir + " has no frames folder (" + frames_dir + ")");
  }
  std::map<int, std::string> frames;
  std::string ext = ".jpg";
  for (const auto& entry : fs::directory_iterator(frames_dir, ec)) {
    const std::string file = entry.path().filename().string();
    const std::string stem = entry.path().stem().string();
    std::string e = entry.path().extension().string();
    std::transform(e.begin(), e.end(), e.begin(),
                   [](unsigned char c) { return static_cast<char>(std::tolower(c)); });
    if (stem.size() != 6 || !std::all_of(stem.begin(), stem.end(), ::isdigit)) continue;
    if (e != ".jpg" && e != ".jpeg" && e != ".png") continue;
    const int index = std::atoi(stem.c_str());
    if (frames.count(index)) {
      return InvalidArgument("two files for frame " + std::to_string(index) + " in " + frames_dir +
                             ": " + fs::path(frames[index]).filename().string() + " and " + file);
    }
    frames[index] = entry.path().string();
    ext = entry.path().extension().string();
  }
  if (frames.empty()) {
    return NotFound(frames_dir + " holds no frames (expected 000001.jpg, 000002.jpg, ...)");
  }
  const int last = frames.rbegin()->first;
  for (int f = 1; f <= last; ++f) {
    if (!frames.count(f)) {
      return NotFound("frame " + frames_dir + "/" + FrameName(f, ext) +
                      " is missing (frames must be contiguous from 000001; the last is " +
                      fs::path(frames[last]).filename().string() + ")");
    }
    seq.frame_paths.push_back(frames[f]);
  }

  // Ground truth boxes.
  const std::string gt_path = dir + "/groundtruth.txt";
  auto gt_lines = ReadLines(gt_path);
  if (!gt_lines.ok()) return gt_lines.status();
  REACQ_RETURN_IF_ERROR(
      CheckLineCount(gt_path, gt_lines->size(), frames_dir, seq.num_frames(), ext));
  for (size_t i = 0; i < gt_lines->size(); ++i) {
    auto box = ParseBoxLine(gt_path, static_cast<int>(i + 1), (*gt_lines)[i]);
    if (!box.ok()) return box.status();
    seq.truth.push_back(*box);
  }

  // Optional ground-truth polygons (drawn in the report; the metrics use the boxes).
  const std::string poly_path = dir + "/groundtruth_polygon.txt";
  if (fs::exists(poly_path, ec)) {
    auto lines = ReadLines(poly_path);
    if (!lines.ok()) return lines.status();
    REACQ_RETURN_IF_ERROR(
        CheckLineCount(poly_path, lines->size(), frames_dir, seq.num_frames(), ext));
    for (size_t i = 0; i < lines->size(); ++i) {
      const std::vector<std::string> tokens = Tokens((*lines)[i]);
      if (tokens.empty() || std::any_of(tokens.begin(), tokens.end(), IsNan)) {
        seq.truth_polygons.emplace_back();
        continue;
      }
      auto points = ParsePoints(poly_path, static_cast<int>(i + 1), tokens, 0);
      if (!points.ok()) return points.status();
      seq.truth_polygons.push_back(*points);
    }
  }

  // Teach gesture: one line "FRAME x1 y1 ... xn yn".
  const std::string teach_path = dir + "/teach.txt";
  auto teach_lines = ReadLines(teach_path);
  if (!teach_lines.ok()) return teach_lines.status();
  if (teach_lines->empty()) {
    return InvalidArgument(teach_path + ": empty; expected one line 'FRAME x1 y1 x2 y2 ... xn yn'");
  }
  const std::vector<std::string> tokens = Tokens((*teach_lines)[0]);
  double teach_frame = 0;
  if (tokens.empty() || !ParseDouble(tokens[0], &teach_frame) ||
      teach_frame != std::floor(teach_frame)) {
    return InvalidArgument(Where(teach_path, 1) + "expected 'FRAME x1 y1 ... xn yn' with an " +
                           "integer frame first, got '" + (*teach_lines)[0] + "'");
  }
  seq.teach_frame = static_cast<int>(teach_frame);
  if (seq.teach_frame < 1 || seq.teach_frame > seq.num_frames()) {
    return InvalidArgument(Where(teach_path, 1) + "teach frame " + tokens[0] +
                           " is outside the sequence's frames 1.." +
                           std::to_string(seq.num_frames()));
  }
  auto polygon = ParsePoints(teach_path, 1, tokens, 1);
  if (!polygon.ok()) return polygon.status();
  seq.teach_polygon = *polygon;
  if (seq.teach_polygon.size() < 3) {
    return InvalidArgument(Where(teach_path, 1) + "the gesture has " +
                           std::to_string(seq.teach_polygon.size()) +
                           " points; it needs at least 3");
  }
  if (seq.teach_box().area() <= 0) {
    return InvalidArgument(Where(teach_path, 1) + "the gesture has zero area");
  }
  return seq;
}

int64_t NominalTimestampNs(int frame) {
  return static_cast<int64_t>(frame - 1) * 1000000000LL / 30;
}

StatusOr<cv::Mat> ReadFrame(const Sequence& sequence, int frame) {
  if (frame < 1 || frame > sequence.num_frames()) {
    return NotFound("frame " + std::to_string(frame) + " is outside " + sequence.dir + " (1.." +
                    std::to_string(sequence.num_frames()) + ")");
  }
  const std::string& path = sequence.frame_paths[frame - 1];
  cv::Mat image;
  try {
    image = cv::imread(path, cv::IMREAD_COLOR);
  } catch (const cv::Exception& e) {
    return InvalidArgument("cannot decode frame " + path + ": " + e.what());
  }
  if (image.empty()) {
    return InvalidArgument("cannot decode frame " + path + " (unreadable or not an image; frame " +
                           std::to_string(frame) + " of " + sequence.name + ")");
  }
  if (sequence.frame_scale != 1.0) {
    cv::Mat resized;
    cv::resize(image, resized, cv::Size(), sequence.frame_scale, sequence.frame_scale,
               sequence.frame_scale < 1.0 ? cv::INTER_AREA : cv::INTER_LINEAR);
    return resized;
  }
  return image;
}

Sequence ScaledSequence(const Sequence& sequence, double factor) {
  Sequence v = sequence;
  std::ostringstream tag;
  tag << "@x" << factor;
  v.name = sequence.name + tag.str();
  v.base = v.name;
  v.frame_scale = sequence.frame_scale * factor;
  for (std::optional<Box>& b : v.truth) {
    if (b) *b = Box{b->x * factor, b->y * factor, b->w * factor, b->h * factor};
  }
  for (std::vector<Point>& polygon : v.truth_polygons) {
    for (Point& p : polygon) p = Point{p.x * factor, p.y * factor};
  }
  for (Point& p : v.teach_polygon) p = Point{p.x * factor, p.y * factor};
  return v;
}

std::vector<int> EvaluatedFrames(const Sequence& sequence, int stride, int max_frames) {
  std::vector<int> frames;
  const int last =
      max_frames > 0 ? std::min(max_frames, sequence.num_frames()) : sequence.num_frames();
  for (int f = sequence.teach_frame + std::max(stride, 1); f <= last; f += std::max(stride, 1)) {
    frames.push_back(f);
  }
  return frames;
}

namespace {

std::vector<Point> BoxPolygon(const Box& b) {
  return {{b.x, b.y}, {b.x + b.w, b.y}, {b.x + b.w, b.y + b.h}, {b.x, b.y + b.h}};
}

// The sequence played in `order` (loaded frame numbers) and taught on its first frame from the
// ground truth there.
Sequence Reordered(const Sequence& s, const std::vector<int>& order, const std::string& tag) {
  Sequence v;
  v.name = s.name + "~" + tag;
  v.dir = s.dir;
  v.base = s.name;
  v.variant = tag;
  v.source_frames = order;
  v.frame_scale = s.frame_scale;
  for (int f : order) {
    v.frame_paths.push_back(s.frame_paths[f - 1]);
    v.truth.push_back(s.truth[f - 1]);
    if (!s.truth_polygons.empty()) v.truth_polygons.push_back(s.truth_polygons[f - 1]);
  }
  v.teach_frame = 1;
  if (!v.truth_polygons.empty() && v.truth_polygons[0].size() >= 3) {
    v.teach_polygon = v.truth_polygons[0];
  } else if (v.truth[0]) {
    v.teach_polygon = BoxPolygon(*v.truth[0]);
  }
  return v;
}

// From `order`'s index `from`, the first index with truth; -1 when none.
int FirstWithTruth(const Sequence& s, const std::vector<int>& order, int from) {
  for (int i = std::max(from, 0); i < static_cast<int>(order.size()); ++i) {
    if (s.truth[order[i] - 1]) return i;
  }
  return -1;
}

}  // namespace

std::vector<Sequence> ProtocolVariants(const Sequence& sequence, int tre, bool reverse, bool sre,
                                       const cv::Size& frame_size) {
  std::vector<Sequence> out;
  Sequence self = sequence;
  self.base = sequence.name;
  out.push_back(self);
  const int n = sequence.num_frames();
  const int starts = std::max(tre, 1);
  // Forward: the loaded sequence's frames from each start.
  std::vector<int> forward;
  for (int f = 1; f <= n; ++f) forward.push_back(f);
  int previous = sequence.teach_frame - 1;  // index of the previous start
  for (int k = 1; k < starts; ++k) {
    const int at = FirstWithTruth(sequence, forward,
                                  std::max(previous + 1, static_cast<int>(std::lround(
                                                             static_cast<double>(k) * n / starts))));
    if (at < 0 || at >= n - 1) break;
    previous = at;
    out.push_back(Reordered(sequence, std::vector<int>(forward.begin() + at, forward.end()),
                            "f" + std::to_string(k + 1)));
  }
  if (reverse) {
    const std::vector<int> backward(forward.rbegin(), forward.rend());
    previous = -1;
    for (int k = 0; k < starts; ++k) {
      const int at = FirstWithTruth(
          sequence, backward,
          std::max(previous + 1, static_cast<int>(std::lround(static_cast<double>(k) * n / starts))));
      if (at < 0 || at >= n - 1) break;
      previous = at;
      out.push_back(Reordered(sequence, std::vector<int>(backward.begin() + at, backward.end()),
                              "b" + std::to_string(k + 1)));
    }
  }
  if (sre && !sequence.teach_polygon.empty()) {
    const Box b = sequence.teach_box();
    Point c{0, 0};
    for (const Point& p : sequence.teach_polygon) {
      c.x += p.x;
      c.y += p.y;
    }
    c.x /= static_cast<double>(sequence.teach_polygon.size());
    c.y /= static_cast<double>(sequence.teach_polygon.size());
    struct Perturbation {
      const char* tag;
      double dx, dy, scale;  // dx, dy in units of the gesture's width and height
    };
    const Perturbation perturbations[] = {{"sre-l", -0.1, 0, 1},  {"sre-r", 0.1, 0, 1},
                                          {"sre-u", 0, -0.1, 1},  {"sre-d", 0, 0.1, 1},
                                          {"sre-0.9", 0, 0, 0.9}, {"sre-1.1", 0, 0, 1.1}};
    for (const Perturbation& q : perturbations) {
      Sequence v = sequence;
      v.name = sequence.name + "~" + q.tag;
      v.base = sequence.name;
      v.variant = q.tag;
      for (Point& p : v.teach_polygon) {
        p.x = c.x + (p.x - c.x) * q.scale + q.dx * b.w;
        p.y = c.y + (p.y - c.y) * q.scale + q.dy * b.h;
        if (frame_size.width > 0) {
          p.x = std::clamp(p.x, 0.0, static_cast<double>(frame_size.width - 1));
          p.y = std::clamp(p.y, 0.0, static_cast<double>(frame_size.height - 1));
        }
      }
      out.push_back(std::move(v));
    }
  }
  return out;
}

StatusOr<std::vector<std::string>> ExpandSequenceDirs(const std::vector<std::string>& args) {
  std::vector<std::string> out;
  std::error_code ec;
  for (const std::string& arg : args) {
    if (!fs::exists(arg, ec)) return NotFound("sequence folder " + arg + " does not exist");
    if (!fs::is_directory(arg, ec)) return InvalidArgument(arg + " is not a folder");
    if (fs::exists(fs::path(arg) / "teach.txt", ec) || fs::exists(fs::path(arg) / "frames", ec)) {
      out.push_back(arg);
      continue;
    }
    std::vector<std::string> children;
    for (const auto& entry : fs::directory_iterator(arg, ec)) {
      if (entry.is_directory() && fs::exists(entry.path() / "teach.txt", ec)) {
        children.push_back(entry.path().string());
      }
    }
    if (children.empty()) {
      return NotFound(arg + " is neither a sequence (no teach.txt, no frames/) nor a folder of " +
                      "sequences");
    }
    std::sort(children.begin(), children.end());
    out.insert(out.end(), children.begin(), children.end());
  }
  return out;
}

}  // namespace reacq::eval
