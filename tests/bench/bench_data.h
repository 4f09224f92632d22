// reacq-bench's inputs: real frames scaled to the paper's 1296x964, and databases of N objects x
// M views cut from them. An object is one cell of a 4 x 3 grid over the frames of one segment of
// a shared video sequence; its M views are that cell in M frames of the segment (the same scene
// region seen at M times, as augmentation would collect it), so every view is real image content
// and no two views share descriptors. Those give 149 objects; a larger database (a warehouse's
// 1,000 objects) goes on with the cells of a finer 8 x 6 grid over segments of frames that the
// 4 x 3 objects and the query frames never use (FineSegments).
#pragma once

#include <cstdint>
#include <map>
#include <memory>
#include <opencv2/core.hpp>
#include <string>
#include <vector>

#include "core/common/status.h"
#include "core/features/features.h"
#include "core/model/model.h"
#include "core/store/object_store.h"

namespace reacq::bench {

constexpr int kFrameWidth = 1296;  // px, the paper's frame size
constexpr int kFrameHeight = 964;
constexpr int kGridCols = 4;
constexpr int kGridRows = 3;

// Reads an image and scales it to kFrameWidth x kFrameHeight (BGR).
StatusOr<cv::Mat> LoadFrame(const std::string& path);

// One segment of a sequence: the frames start, start + step, ... (1-based file numbers), or the
// listed `files` when there are any.
struct Segment {
  std::string sequence;
  int start = 1;
  int step = 1;
  std::vector<int> files;
  int File(int index) const { return files.empty() ? start + index * step : files[index]; }
};

struct SourceFrame {
  std::string path;
  cv::Mat image;        // 1296 x 964 BGR
  FeatureSet features;  // SIFT of the whole frame (the FramePool's FeatureOptions)
};

// The gesture of grid cell `cell` (0 .. kGridCols * kGridRows - 1): the cell inset by 16 px.
std::vector<cv::Point2d> CellPolygon(int cell);
// The same for a cols x rows grid, inset by `inset` px.
std::vector<cv::Point2d> GridCellPolygon(int cell, int cols, int rows, double inset);
constexpr int kFineGridCols = 8;
constexpr int kFineGridRows = 6;

// Builds and caches the frames and their features, loading each at most once.
class FramePool {
 public:
  FramePool(std::string data_dir, FeatureOptions features);
  const std::string& data_dir() const { return data_dir_; }
  std::string PathOf(const Segment& segment, int index) const;
  // Frame `index` (0-based view index) of `segment`: file (start + index * step).
  StatusOr<const SourceFrame*> Get(const Segment& segment, int index);
  StatusOr<const SourceFrame*> GetPath(const std::string& path);
  size_t size() const { return frames_.size(); }
  double extract_ms_total() const { return extract_ms_total_; }

 private:
  std::string data_dir_;
  FeatureOptions features_;
  std::map<std::string, std::unique_ptr<SourceFrame>> frames_;
  double extract_ms_total_ = 0.0;
};

struct DatabaseSpec {
  int objects = 1;
  int views = 1;
  std::string Key() const { return std::to_string(objects) + "x" + std::to_string(views); }
};

struct Database {
  DatabaseSpec spec;
  std::vector<Object> objects;  // ids 1..N, views 1..M
  int64_t total_views = 0;
  int64_t total_keypoints = 0;
  std::vector<std::string> sources;  // "sequence@start step S: K objects", per segment used
};

// The segments objects are drawn from, in order (object k: segment k / 12, cell k % 12).
std::vector<Segment> DefaultSegments();
// Segments of `views` frames each for the 8 x 6 objects, round-robin over the five video
// sequences, of frames that no default segment holds (in its first `views` frames) and that are
// not in `reserved` (paths, e.g. the bench's query frames); a frame is used by one segment only.
std::vector<Segment> FineSegments(const std::string& data_dir, int views,
                                  const std::vector<std::string>& reserved);

// Builds the database of spec.objects x spec.views from `pool`. Cells whose first view holds
// fewer than `min_teach_keypoints` keypoints are skipped (a user would not circle them).
// Past the 4 x 3 objects, the 8 x 6 cells of FineSegments(pool's data, spec.views, reserved).
StatusOr<Database> BuildDatabase(const DatabaseSpec& spec, FramePool* pool,
                                 int min_teach_keypoints = 50,
                                 const std::vector<std::string>& reserved = {});

// A view as Teach would build it for `polygon` in `frame` with an ideal camera.
View MakeView(const SourceFrame& frame, const std::vector<cv::Point2d>& polygon, int64_t id,
              int64_t timestamp_ns);

// Inserts every object of `db` into `store`.
Status FillStore(const Database& db, ObjectStore* store);

}  // namespace reacq::bench
