// The tests' PostgreSQL: a real server, no mock. REACQ_TEST_PG_URI (set by scripts/test.sh, which
// starts a throwaway cluster with tests/pg/start-pg.sh) names an administrator connection; where
// it is unset the first test that needs it starts a cluster of its own the same way (stopped when
// the process exits). Each test gets a fresh database of its own.
#pragma once

#include <cstdint>
#include <string>

namespace reacq::testing {

// The administrator URI, or "" when PostgreSQL cannot be installed or started (`why` says why).
std::string PgAdminUri(std::string* why);
// The cluster's directory (for tests/pg/start-pg.sh halt|resume), "" when unknown.
std::string PgClusterDir();
// Path of tests/pg/start-pg.sh.
std::string PgScript();

// A fresh database, dropped (with its connections) when this goes.
class PgDatabase {
 public:
  PgDatabase();  // uri() is "" when PostgreSQL is not available (skip_reason() says why)
  ~PgDatabase();
  PgDatabase(const PgDatabase&) = delete;
  PgDatabase& operator=(const PgDatabase&) = delete;
  const std::string& uri() const { return uri_; }
  const std::string& name() const { return name_; }
  const std::string& skip_reason() const { return why_; }
  // Runs SQL on the database with a connection of its own; throws on error.
  void Exec(const std::string& sql) const;
  // The first column of the first row, as an integer.
  int64_t QueryInt(const std::string& sql) const;

 private:
  std::string admin_;
  std::string uri_;
  std::string name_;
  std::string why_;
};

}  // namespace reacq::testing
