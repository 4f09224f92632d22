// Drawing of detections on frames, as a person wants to see them: the reconstituted gesture as a
// closed outline with a labelled tag ("tire pallet 0.42").
#pragma once

#include <string>

#include <opencv2/core.hpp>

#include "core/geometry/polygon.h"

namespace reacq {

// Returns a BGR copy of `image` (grey input is converted) for drawing on.
cv::Mat ToBgr(const cv::Mat& image);
// Draws `polygon` (px) closed, `thickness` scaled to the image size, and `label` in a filled tag
// at its top-left vertex. `color` is BGR.
void DrawLabelledPolygon(cv::Mat* bgr, const Polygon& polygon, const std::string& label,
                         const cv::Scalar& color);

// Distinct, readable colours for object ids.
cv::Scalar ColorForId(int64_t id);

}  // namespace reacq
