// The series reacq-server exposes at --metrics-listen (deploy/grafana/reacq.json charts them):
//   reacq_frames_received_total{camera}     frames arrived on Detect streams
//   reacq_frames_processed_total{camera}    frames detected and answered
//   reacq_frames_dropped_total{camera}      frames dropped unprocessed (queue full, byte budget)
//   reacq_frames_failed_total{camera}       frames refused (bad image) or failed (server fault)
//   reacq_detect_processing_seconds         histogram: decode + detect of one frame
//   reacq_detect_latency_seconds            histogram: arrival at the server -> response ready
//                                           (queueing included)
//   reacq_rpc_total{service,method,code}    finished calls by gRPC status code (streams too)
//   reacq_rpc_seconds{method}               histogram: duration of unary calls (Teach, ...)
//   reacq_store_write_seconds{op}           histogram: object-database writes
//   reacq_store_errors_total{op}            object-database writes that failed
//   reacq_store_queued_writes{kind}         Detect's writes waiting for their commit (view,
//                                           last_seen: core/store/write_behind.h)
//   reacq_store_writes_dropped_total{kind}  grown views not added: the write queue was full
//   reacq_store_write_batches_total         commits of Detect's queued writes
//   reacq_active_streams{kind}              open Detect / Watch streams
//   reacq_queued_frames, reacq_queued_bytes frames waiting in all Detect queues
//   reacq_objects, reacq_views              the model
//   reacq_index_keypoints                   keypoints over every view (the index size)
//   reacq_memory_bound_bytes                the documented worst case (docs/MEMORY.md)
//   process_resident_memory_bytes           RSS
//   reacq_build_info{version}               1
#pragma once

#include <string>

#include "server/metrics.h"

namespace reacq::server {

inline constexpr const char* kFramesReceived = "reacq_frames_received_total";
inline constexpr const char* kFramesProcessed = "reacq_frames_processed_total";
inline constexpr const char* kFramesDropped = "reacq_frames_dropped_total";
inline constexpr const char* kFramesFailed = "reacq_frames_failed_total";
inline constexpr const char* kDetectProcessing = "reacq_detect_processing_seconds";
inline constexpr const char* kDetectLatency = "reacq_detect_latency_seconds";
inline constexpr const char* kRpcTotal = "reacq_rpc_total";
inline constexpr const char* kRpcSeconds = "reacq_rpc_seconds";
inline constexpr const char* kStoreWriteSeconds = "reacq_store_write_seconds";
inline constexpr const char* kStoreErrors = "reacq_store_errors_total";
inline constexpr const char* kStoreQueuedWrites = "reacq_store_queued_writes";
inline constexpr const char* kStoreWritesDropped = "reacq_store_writes_dropped_total";
inline constexpr const char* kStoreBatches = "reacq_store_write_batches_total";

// Declares every series above (the gauges are set by a collector the server adds).
void DeclareServerMetrics(Metrics* metrics);

// A client's camera id as a label value: "" is the default camera; cut at 64 bytes.
std::string CameraLabel(const std::string& camera_id);

}  // namespace reacq::server
