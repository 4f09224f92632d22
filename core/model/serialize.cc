// Binary format of an object (version 1), little-endian:
//   "RQOB" u32 version | i64 id | str name | i64 created_ns | i64 next_view_id
//   | u8 has_last_seen [last_seen] | u8 has_world [world] | u32 n_views | n x (u32 len, view)
// A view: "RQVW" u32 version | i64 id | i64 timestamp_ns | str camera | u8 from_user
//   | polygon gesture | polygon teach_gesture_undistorted | 9 x f64 teach_from_view
//   | u8 has_pose [6 x f64] | i32 width | i32 height | f64 scale_to_teach
//   | u32 n | n x (f64 x, f64 y, f64 ux, f64 uy) | n x 128 bytes descriptors
// Strings and polygons are length-prefixed (u32). Readers check every length against the bytes
// left, so corrupt input is DATA_LOSS, never a crash.
#include <cstring>
#include <type_traits>

#include "core/model/model.h"

namespace reacq {
namespace {

constexpr char kObjectMagic[4] = {'R', 'Q', 'O', 'B'};
constexpr char kViewMagic[4] = {'R', 'Q', 'V', 'W'};
constexpr uint32_t kMaxCount = 1u << 24;

class Writer {
 public:
  template <typename T>
  void Put(T v) {
    static_assert(std::is_arithmetic<T>::value, "arithmetic only");
    char b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));  // the format is little-endian, as every target we build for
    out_.append(b, sizeof(T));
  }
  void Bytes(const void* p, size_t n) { out_.append(static_cast<const char*>(p), n); }
  void Str(const std::string& s) {
    Put<uint32_t>(static_cast<uint32_t>(s.size()));
    out_ += s;
  }
  void Poly(const Polygon& p) {
    Put<uint32_t>(static_cast<uint32_t>(p.size()));
    for (const auto& q : p) {
      Put(q.x);
      Put(q.y);
    }
  }
  void Pose(const std::optional<Pose6D>& p) {
    Put<uint8_t>(p.has_value());
    if (p) {
      Put(p->x_m);
      Put(p->y_m);
      Put(p->z_m);
      Put(p->roll_rad);
      Put(p->pitch_rad);
      Put(p->yaw_rad);
    }
  }
  std::string& out() { return out_; }

 private:
  std::string out_;
};

class Reader {
 public:
  explicit Reader(const std::string& in) : in_(in) {}
  template <typename T>
  bool Get(T* v) {
    if (pos_ + sizeof(T) > in_.size()) return false;
    std::memcpy(v, in_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return true;
  }
  bool Bytes(void* p, size_t n) {
    if (n > in_.size() - pos_) return false;
    std::memcpy(p, in_.data() + pos_, n);
    pos_ += n;
    return true;
  }
  bool Str(std::string* s) {
    uint32_t n;
    if (!Get(&n) || n > in_.size() - pos_) return false;
    s->assign(in_.data() + pos_, n);
    pos_ += n;
    return true;
  }
  bool Poly(Polygon* p) {
    uint32_t n;
    if (!Get(&n) || n > kMaxCount || static_cast<size_t>(n) * 16 > in_.size() - pos_) return false;
    p->resize(n);
    for (auto& q : *p) {
      if (!Get(&q.x) || !Get(&q.y)) return false;
    }
    return true;
  }
  bool Pose(std::optional<Pose6D>* p) {
    uint8_t has;
    if (!Get(&has)) return false;
    if (!has) {
      p->reset();
      return true;
    }
    Pose6D v;
    if (!Get(&v.x_m) || !Get(&v.y_m) || !Get(&v.z_m) || !Get(&v.roll_rad) || !Get(&v.pitch_rad) ||
        !Get(&v.yaw_rad)) {
      return false;
    }
    *p = v;
    return true;
  }
  size_t left() const { return in_.size() - pos_; }

 private:
  const std::string& in_;
  size_t pos_ = 0;
};

void WriteView(Writer& w, const View& v) {
  w.Bytes(kViewMagic, 4);
  w.Put<uint32_t>(kObjectFormatVersion);
  w.Put<int64_t>(v.id);
  w.Put<int64_t>(v.timestamp_ns);
  w.Str(v.camera_id);
  w.Put<uint8_t>(v.from_user);
  w.Poly(v.gesture);
  w.Poly(v.teach_gesture_undistorted);
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) w.Put<double>(v.teach_from_view(r, c));
  }
  w.Pose(v.robot_pose);
  w.Put<int32_t>(v.image_width);
  w.Put<int32_t>(v.image_height);
  w.Put<double>(v.scale_to_teach);
  const uint32_t n = static_cast<uint32_t>(v.points.size());
  w.Put<uint32_t>(n);
  for (uint32_t i = 0; i < n; ++i) {
    w.Put(v.points[i].x);
    w.Put(v.points[i].y);
    const cv::Point2d u = i < v.points_undistorted.size() ? v.points_undistorted[i] : v.points[i];
    w.Put(u.x);
    w.Put(u.y);
  }
  for (uint32_t i = 0; i < n; ++i) w.Bytes(v.descriptors.ptr<uint8_t>(static_cast<int>(i)), 128);
}

Status ReadView(Reader& r, View* v) {
  char magic[4];
  uint32_t version;
  if (!r.Bytes(magic, 4) || std::memcmp(magic, kViewMagic, 4) != 0) {
    return DataLoss("serialised view: bad magic (not a Reacq view)");
  }
  if (!r.Get(&version)) return DataLoss("serialised view: truncated header");
  if (version != kObjectFormatVersion) {
    return FailedPrecondition("serialised view has format version " + std::to_string(version) +
                              "; this build reads version " +
                              std::to_string(kObjectFormatVersion));
  }
  uint8_t from_user;
  if (!r.Get(&v->id) || !r.Get(&v->timestamp_ns) || !r.Str(&v->camera_id) || !r.Get(&from_user) ||
      !r.Poly(&v->gesture) || !r.Poly(&v->teach_gesture_undistorted)) {
    return DataLoss("serialised view: truncated");
  }
  v->from_user = from_user != 0;
  for (int i = 0; i < 3; ++i) {
    for (int c = 0; c < 3; ++c) {
      if (!r.Get(&v->teach_from_view(i, c))) return DataLoss("serialised view: truncated");
    }
  }
  int32_t w, h;
  uint32_t n;
  if (!r.Pose(&v->robot_pose) || !r.Get(&w) || !r.Get(&h) || !r.Get(&v->scale_to_teach) ||
      !r.Get(&n)) {
    return DataLoss("serialised view: truncated");
  }
  v->image_width = w;
  v->image_height = h;
  if (n > kMaxCount || static_cast<size_t>(n) * (32 + 128) > r.left()) {
    return DataLoss("serialised view: keypoint count " + std::to_string(n) +
                    " exceeds the data left");
  }
  v->points.resize(n);
  v->points_undistorted.resize(n);
  for (uint32_t i = 0; i < n; ++i) {
    r.Get(&v->points[i].x);
    r.Get(&v->points[i].y);
    r.Get(&v->points_undistorted[i].x);
    r.Get(&v->points_undistorted[i].y);
  }
  v->descriptors = cv::Mat(static_cast<int>(n), 128, CV_8U);
  if (n > 0 && !r.Bytes(v->descriptors.data, static_cast<size_t>(n) * 128)) {
    return DataLoss("serialised view: truncated descriptors");
  }
  return Status::Ok();
}

}  // namespace

std::string SerializeView(const View& view) {
  Writer w;
  WriteView(w, view);
  return std::move(w.out());
}

StatusOr<View> DeserializeView(const std::string& bytes) {
  Reader r(bytes);
  View v;
  REACQ_RETURN_IF_ERROR(ReadView(r, &v));
  if (r.left() != 0) return DataLoss("serialised view: trailing bytes");
  return v;
}

std::string SerializeObject(const Object& object) {
  Writer w;
  w.Bytes(kObjectMagic, 4);
  w.Put<uint32_t>(kObjectFormatVersion);
  w.Put<int64_t>(object.id);
  w.Str(object.name);
  w.Put<int64_t>(object.created_ns);
  w.Put<int64_t>(object.next_view_id);
  w.Put<uint8_t>(object.last_seen.has_value());
  if (object.last_seen) {
    const LastSeen& s = *object.last_seen;
    w.Put<int64_t>(s.timestamp_ns);
    w.Str(s.camera_id);
    w.Poly(s.polygon);
    w.Put<double>(s.confidence);
    w.Put<int64_t>(s.view_id);
    w.Pose(s.robot_pose);
  }
  w.Put<uint8_t>(object.world.has_value());
  if (object.world) {
    w.Put(object.world->x_m);
    w.Put(object.world->y_m);
    w.Put(object.world->z_m);
    w.Put(object.world->heading_rad);
  }
  w.Put<uint32_t>(static_cast<uint32_t>(object.views.size()));
  for (const View& v : object.views) {
    const std::string bytes = SerializeView(v);
    w.Put<uint32_t>(static_cast<uint32_t>(bytes.size()));
    w.Bytes(bytes.data(), bytes.size());
  }
  return std::move(w.out());
}

StatusOr<Object> DeserializeObject(const std::string& bytes) {
  Reader r(bytes);
  char magic[4];
  uint32_t version;
  if (!r.Bytes(magic, 4) || std::memcmp(magic, kObjectMagic, 4) != 0) {
    return DataLoss("serialised object: bad magic (not a Reacq object)");
  }
  if (!r.Get(&version)) return DataLoss("serialised object: truncated header");
  if (version != kObjectFormatVersion) {
    return FailedPrecondition("serialised object has format version " + std::to_string(version) +
                              "; this build reads version " +
                              std::to_string(kObjectFormatVersion));
  }
  Object o;
  uint8_t has_seen;
  if (!r.Get(&o.id) || !r.Str(&o.name) || !r.Get(&o.created_ns) || !r.Get(&o.next_view_id) ||
      !r.Get(&has_seen)) {
    return DataLoss("serialised object: truncated");
  }
  if (has_seen) {
    LastSeen s;
    if (!r.Get(&s.timestamp_ns) || !r.Str(&s.camera_id) || !r.Poly(&s.polygon) ||
        !r.Get(&s.confidence) || !r.Get(&s.view_id) || !r.Pose(&s.robot_pose)) {
      return DataLoss("serialised object: truncated last-seen record");
    }
    o.last_seen = s;
  }
  uint8_t has_world;
  if (!r.Get(&has_world)) return DataLoss("serialised object: truncated");
  if (has_world) {
    WorldEstimate e;
    if (!r.Get(&e.x_m) || !r.Get(&e.y_m) || !r.Get(&e.z_m) || !r.Get(&e.heading_rad)) {
      return DataLoss("serialised object: truncated world estimate");
    }
    o.world = e;
  }
  uint32_t n;
  if (!r.Get(&n) || n > kMaxCount) return DataLoss("serialised object: bad view count");
  for (uint32_t i = 0; i < n; ++i) {
    uint32_t len;
    if (!r.Get(&len) || len > r.left()) return DataLoss("serialised object: truncated view");
    std::string chunk(len, '\0');
    r.Bytes(chunk.data(), len);
    StatusOr<View> v = DeserializeView(chunk);
    if (!v.ok()) return v.status();
    o.views.push_back(std::move(*v));
  }
  if (r.left() != 0) return DataLoss("serialised object: trailing bytes");
  return o;
}

}  // namespace reacq
