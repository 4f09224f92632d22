// The one storage format of a View, shared by the SQLite and PostgreSQL stores: core/model's
// SerializeView blob ("RQVW", versioned), in a row keyed by (object_id, view_id). A new View
// field is added to core/model/serialize.cc only.
#pragma once

#include <cstdint>
#include <string>

#include "core/common/status.h"
#include "core/model/model.h"

namespace reacq::view_blob {

// INVALID_ARGUMENT naming `what` for a view SerializeView cannot hold: its format has as many
// 128-byte descriptor rows as points, and as many undistorted points.
inline Status CheckStorable(const std::string& what, const View& view) {
  const size_t n = view.points.size();
  if (view.points_undistorted.size() != n) {
    return InvalidArgument(what + ": " + std::to_string(n) + " points but " +
                           std::to_string(view.points_undistorted.size()) + " undistorted points");
  }
  if (n > 0 && (view.descriptors.rows != static_cast<int>(n) || view.descriptors.cols != 128 ||
                view.descriptors.type() != CV_8U)) {
    return InvalidArgument(what + ": " + std::to_string(n) +
                           " points need as many 128-byte descriptor rows (got " +
                           std::to_string(view.descriptors.rows) + " x " +
                           std::to_string(view.descriptors.cols) + ")");
  }
  return Status::Ok();
}

// The view of row (object_id, view_id); the row's error, naming the view, when the blob is not
// a view or holds another view id.
inline StatusOr<View> Decode(const std::string& bytes, int64_t view_id, const std::string& what) {
  StatusOr<View> view = DeserializeView(bytes);
  if (!view.ok()) return Status(view.status().code(), what + ": " + view.status().message());
  if (view->id != view_id) return DataLoss(what + ": the blob holds view " + std::to_string(view->id));
  return view;
}

}  // namespace reacq::view_blob
