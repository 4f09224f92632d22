#include "server/service_state.h"

#include <spdlog/spdlog.h>

namespace reacq::server {

double MsSince(std::chrono::steady_clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

std::string ForLog(const std::string& text) {
  std::string out = text.substr(0, 80);
  for (char& c : out) {
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f || c == '"') c = '?';
  }
  return text.size() > 80 ? out + "..." : out;
}

std::string UserForLog(const grpc::ServerContext& context) {
  const auto& metadata = context.client_metadata();
  const auto it = metadata.find("reacq-user");
  if (it == metadata.end() || it->second.empty()) return "-";
  std::string user = ForLog(std::string(it->second.data(), it->second.size()));
  for (char& c : user) {
    if (c == ' ') c = '?';
  }
  return user;
}

bool ServiceState::AdmitStream(bool detect, grpc::Status* refusal) {
  std::lock_guard<std::mutex> lock(stats_mutex);
  if (shutting_down) {
    *refusal = grpc::Status(grpc::StatusCode::UNAVAILABLE, "the server is shutting down");
    return false;
  }
  int& active = detect ? stats.active_detect_streams : stats.active_watch_streams;
  const int limit = detect ? options.limits.max_detect_streams : options.limits.max_watch_streams;
  if (active >= limit) {
    ++stats.streams_refused;
    *refusal = grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                            std::string("too many concurrent ") + (detect ? "Detect" : "Watch") +
                                " streams: " + std::to_string(active) + " open, the limit is " +
                                std::to_string(limit) +
                                (detect ? " (--max-detect-streams)" : " (--max-watch-streams)"));
    return false;
  }
  ++active;
  return true;
}

bool ServiceState::ReceivedRecently(const std::string& camera_id) const {
  std::lock_guard<std::mutex> lock(recent_mutex);
  const auto it = last_frame_at.find(camera_id);
  return it != last_frame_at.end() &&
         std::chrono::duration<double>(std::chrono::steady_clock::now() - it->second).count() <=
             kWatchRecentFrameS;
}

void ServiceState::NoteFrameReceived(const std::string& camera_id) {
  const auto now = std::chrono::steady_clock::now();
  std::lock_guard<std::mutex> lock(recent_mutex);
  last_frame_at[camera_id] = now;
  // Bounded against clients inventing camera ids: the silent ones go when there are many.
  constexpr size_t kMaxCameras = 4096;
  if (last_frame_at.size() > kMaxCameras) {
    for (auto it = last_frame_at.begin(); it != last_frame_at.end();) {
      if (std::chrono::duration<double>(now - it->second).count() > kWatchRecentFrameS) {
        it = last_frame_at.erase(it);
      } else {
        ++it;
      }
    }
  }
}

bool ServiceState::HasAdminScope(const grpc::ServerContextBase& context) const {
  const std::shared_ptr<const TokenTable> table = std::atomic_load(&tokens);
  if (table == nullptr) return true;
  const auto& metadata = context.client_metadata();
  const auto it = metadata.find("authorization");
  const bool present = it != metadata.end();
  const std::string_view value =
      present ? std::string_view(it->second.data(), it->second.size()) : std::string_view();
  return table->Check(present, value, Scope::kAdmin) == TokenTable::Outcome::kAllowed;
}

grpc::Status ServiceState::Authorize(const grpc::ServerContextBase& context,
                                     const char* method) const {
  const std::shared_ptr<const TokenTable> table = std::atomic_load(&tokens);
  if (table == nullptr) return grpc::Status::OK;
  const std::string full_method =
      std::string("/") + v1::Reacquisition::service_full_name() + "/" + method;
  const Scope required = RequiredScope(full_method);
  const auto& metadata = context.client_metadata();
  const auto it = metadata.find("authorization");
  const bool present = it != metadata.end();
  const std::string_view value =
      present ? std::string_view(it->second.data(), it->second.size()) : std::string_view();
  switch (table->Check(present, value, required)) {
    case TokenTable::Outcome::kAllowed:
      return grpc::Status::OK;
    case TokenTable::Outcome::kUnauthenticated:
      spdlog::warn("unauthenticated call refused: method={} peer={} token={}", method,
                   context.peer(), present ? "not valid" : "none");
      return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                          std::string(method) + " needs a valid token: send 'authorization: " +
                              "Bearer TOKEN' (clients: --token-file FILE or REACQ_TOKEN)");
    case TokenTable::Outcome::kPermissionDenied:
      spdlog::warn("call refused for its scope: method={} needs={} peer={}", method,
                   ScopeName(required), context.peer());
      return grpc::Status(grpc::StatusCode::PERMISSION_DENIED,
                          std::string(method) + " needs a token of scope '" + ScopeName(required) +
                              "'; this token does not have it");
  }
  return grpc::Status(grpc::StatusCode::INTERNAL, "authorization");
}

void ServiceState::StreamDone(bool detect) {
  std::lock_guard<std::mutex> lock(stats_mutex);
  --(detect ? stats.active_detect_streams : stats.active_watch_streams);
  streams_done.notify_all();
}

}  // namespace reacq::server
