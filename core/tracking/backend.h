// How a track follows its region from one frame to the next: one class per method, chosen once
// by TrackOptions::method (BackendFor). Nothing else in the engine branches on the method's name:
// what differs between the methods is asked of the backend.
//   LucasKanadeBackend ("lk"): pyramidal Lucas-Kanade on corners inside the region,
//     forward-backward checked, a robust similarity (or affine, homography) per frame; falls
//     back to contrast-normalised frames when the raw grey loses the region; keeps the ring of
//     corners around the region that the appearance bridge reads.
//   CsrtBackend ("csrt"): OpenCV's CSRT on the region's bounding box (a scale and a shift per
//     frame); needs the frame's image to seed, and has no bridge. KCF ("kcf") likewise, on
//     translation alone.
//   AutoBackend ("auto"): per track, at each seed, Lucas-Kanade on a region holding at least
//     twice TrackOptions::min_points corners, CSRT on a smaller or plainer one (issue 30: small
//     objects, which Lucas-Kanade loses within frames).
#pragma once

#include <cstdint>

#include "core/camera/camera.h"
#include "core/geometry/homography.h"
#include "core/geometry/polygon.h"
#include "core/tracking/track.h"

namespace reacq {

class TrackBackend {
 public:
  virtual ~TrackBackend() = default;
  virtual const char* name() const = 0;

  // The backend's part of seeding `track` on `frame` (SeedTrack has set its frame, region and
  // appearance): `polygon` is the region, observed px.
  virtual void Seed(Track* track, const TrackFrame& frame, const Polygon& polygon,
                    const CameraCalibration& camera, const Homography& frame_from_teach,
                    const TrackOptions& options) const = 0;

  // The region's motion from the track's last frame to `current`, in undistorted px (`step`),
  // with the points and ring it carried, in `p` (num_points, points, ring, normalised). False,
  // with p->reason, when the backend lost the region.
  virtual bool Move(Track& track, const TrackFrame& current, const CameraCalibration& camera,
                    int frame_width, int frame_height, const TrackOptions& options,
                    NormalisedFrames* normalised, TrackPrediction* p, Homography* step) const = 0;

  // The backend's part of moving `track` to an accepted prediction (AdvanceTrack).
  virtual void Advance(Track* track, const TrackPrediction& prediction, const TrackFrame& current,
                       const TrackOptions& options) const = 0;

  // The appearance bridge (TrackOptions::bridge_max_s) and its ring run on this backend.
  virtual bool HasBridge() const = 0;
  // Seeding needs the frame's image (a camera's last frame keeps it for the next frame's seeds).
  virtual bool SeedsFromImage() const = 0;

  // Memory the backend adds, for the server's worst-case bound (docs/MEMORY.md): bytes per pixel
  // of a camera's last frame, and bytes per track.
  virtual int64_t FrameBytesPerPixel() const = 0;
  virtual int64_t BytesPerTrack() const = 0;
};

// The backend of `method` ("lk" or "csrt"); null for an unknown name (TrackOptions::Check refuses
// it). In a build without opencv_contrib's tracking module (HaveCsrtBackend() false) the csrt
// backend exists but loses every region.
const TrackBackend* FindBackend(const std::string& method);
// FindBackend for a checked method; Lucas-Kanade for anything else.
const TrackBackend& BackendFor(const std::string& method);
// The backend `track` follows its region with: the one chosen at its seed (track_method auto),
// else BackendFor(options.method).
const TrackBackend& BackendOf(const Track& track, const TrackOptions& options);

}  // namespace reacq
