#include "server/store_sync.h"

#include <spdlog/spdlog.h>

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
  }
  // NOT_FOUND: an object this server does not hold (deleted before its views' changes came).
  if (!s.ok() && s.code() != StatusCode::kNotFound) {
    spdlog::warn("sync: change {} not applied: {}", c.seq, s.ToString());
  }
}

}  // namespace reacq::server
