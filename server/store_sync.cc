#include "server/store_sync.h"

#include <spdlog/spdlog.h>

#include <set>

namespace reacq::server {

void ApplyStoreChange(Reacquirer* engine, const StoreChange& c) {
  Status s;
  switch (c.kind) {
    case StoreChange::Kind::kObjectAdded:
      // Unset when deleted since: its delete comes next.
      if (c.object) engine->ApplyExternalObject(*c.object);
      break;
    case StoreChange::Kind::kViewAdded:
      if (c.view) {
        s = engine->ApplyExternalView(c.object_id, *c.view, c.replaced_view_id);
      } else if (c.replaced_view_id > 0) {
        s = engine->ApplyExternalRemoveView(c.object_id, c.replaced_view_id);
      }
      break;
    case StoreChange::Kind::kViewRemoved:
      s = engine->ApplyExternalRemoveView(c.object_id, c.view_id);
      break;
    case StoreChange::Kind::kRenamed:
      s = engine->ApplyExternalRename(c.object_id, c.name);
      break;
    case StoreChange::Kind::kObjectDeleted:
      engine->ApplyExternalDelete(c.object_id);
      break;
    case StoreChange::Kind::kCameraRegistered:
      if (c.camera) engine->ApplyExternalCamera(c.name, *c.camera);
      break;
  }
  // NOT_FOUND: an object this server does not hold (deleted before its views' changes came).
  if (!s.ok() && s.code() != StatusCode::kNotFound) {
    spdlog::warn("sync: change {} not applied: {}", c.seq, s.ToString());
  }
}

void ReloadFromStore(Reacquirer* engine, std::vector<Object> objects) {
  std::set<int64_t> ids;
  for (const Object& o : objects) ids.insert(o.id);
  int removed = 0;
  for (const ObjectSummary& held : engine->ListObjects()) {
    if (ids.count(held.id) == 0) {
      engine->ApplyExternalDelete(held.id);
      ++removed;
    }
  }
  const size_t n = objects.size();
  for (Object& o : objects) engine->ApplyExternalObject(std::move(o));
  spdlog::info("sync: reloaded {} objects from the database, removed {} it no longer has", n,
               removed);
}

}  // namespace reacq::server
