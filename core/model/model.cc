#include "core/model/model.h"

#include <cmath>

namespace reacq {

Status Pose6D::Check() const {
  const double v[] = {x_m, y_m, z_m, roll_rad, pitch_rad, yaw_rad};
  const char* names[] = {"x", "y", "z", "roll", "pitch", "yaw"};
  for (int i = 0; i < 6; ++i) {
    if (!std::isfinite(v[i])) {
      return InvalidArgument(std::string("pose ") + names[i] + " is not finite (" +
                             std::to_string(v[i]) + ")");
    }
  }
  return Status::Ok();
}

double DistanceM(const Pose6D& a, const Pose6D& b) {
  return std::sqrt((a.x_m - b.x_m) * (a.x_m - b.x_m) + (a.y_m - b.y_m) * (a.y_m - b.y_m) +
                   (a.z_m - b.z_m) * (a.z_m - b.z_m));
}

}  // namespace reacq
