#include "server/server_metrics.h"

#include "server/convert.h"

namespace reacq::server {

void DeclareServerMetrics(Metrics* m) {
  // Seconds: from 1 ms to 10 s (a 4096x4096 frame on a slow core takes seconds).
  const std::vector<double> frame_s = {0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5, 10};
  const std::vector<double> store_s = {0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025,
                                       0.05,   0.1,   0.25,   0.5,   1,    2.5};
  m->DeclareCounter(kFramesReceived, "Frames that arrived on Detect streams, per camera.");
  m->DeclareCounter(kFramesProcessed, "Frames detected and answered, per camera.");
  m->DeclareCounter(kFramesDropped,
                    "Frames dropped unprocessed (queue depth or queued-bytes budget), per camera.");
  m->DeclareCounter(kFramesFailed,
                    "Frames not processed: refused (bad image) or failed (server fault).");
  m->DeclareHistogram(kDetectProcessing, "Decode and detection time of one frame, seconds.",
                      frame_s);
  m->DeclareHistogram(kDetectLatency,
                      "From a frame's arrival at the server to its response being ready to "
                      "write (queueing included), seconds.",
                      frame_s);
  m->DeclareCounter(kRpcTotal, "Finished gRPC calls (streams included) by status code.");
  m->DeclareHistogram(kRpcSeconds, "Duration of unary gRPC calls, seconds.", frame_s);
  m->DeclareHistogram(kStoreWriteSeconds, "Object-database writes, seconds, per operation.",
                      store_s);
  m->DeclareCounter(kStoreErrors, "Object-database writes that failed, per operation.");
  m->DeclareGauge(kStoreQueuedWrites,
                  "Detect's writes (grown views, last-seen records) waiting for their commit.");
  m->DeclareCounter(kStoreWritesDropped,
                    "Grown views not added to the model because the write queue was full.");
  m->DeclareCounter(kStoreBatches, "Commits of Detect's queued writes (one per writer pass).");
  m->DeclareGauge("reacq_active_streams", "Open streams, by kind (detect, watch).");
  m->DeclareGauge("reacq_queued_frames", "Frames waiting in all Detect streams' queues.");
  m->DeclareGauge("reacq_queued_bytes", "Request bytes of the frames waiting in the queues.");
  m->DeclareGauge("reacq_objects", "Objects known.");
  m->DeclareGauge("reacq_views", "Views over all objects.");
  m->DeclareGauge("reacq_index_keypoints", "Keypoints over every view (the matching index).");
  m->DeclareGauge("reacq_memory_bound_bytes",
                  "The documented worst-case resident memory for the limits (docs/MEMORY.md).");
  m->DeclareGauge("process_resident_memory_bytes", "Resident memory of the process, bytes.");
  m->DeclareGauge("reacq_build_info", "The server's version, as a label.");
}

std::string CameraLabel(const std::string& camera_id) {
  if (camera_id.empty()) return kDefaultCameraId;
  return camera_id.substr(0, 64);
}

}  // namespace reacq::server
