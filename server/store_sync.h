// A fleet of servers on one PostgreSQL database: what another server changed is applied to this
// server's engine (memory and index), never written back.
#pragma once

#include "core/engine/reacquirer.h"
#include "server/store/postgres_object_store.h"

namespace reacq::server {

// Applies one change that PostgresObjectStore::StartFollowing hands over.
void ApplyStoreChange(Reacquirer* engine, const StoreChange& change);

// Makes the engine hold exactly `objects` (the whole database, read after the change log was
// pruned past this server's position): each one added or replaced, every other one removed.
void ReloadFromStore(Reacquirer* engine, std::vector<Object> objects);

}  // namespace reacq::server
