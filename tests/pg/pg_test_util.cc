#include "tests/pg/pg_test_util.h"

#include <unistd.h>

#include <atomic>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <pqxx/pqxx>
#include <random>
#include <sstream>

namespace reacq::testing {
namespace {

struct Cluster {
  std::once_flag once;
  std::string uri;
  std::string dir;
  std::string why;
  bool own = false;
  ~Cluster() {
    if (own && !dir.empty()) {
      const std::string cmd = "bash '" + PgScript() + "' stop '" + dir + "' >/dev/null 2>&1";
      if (std::system(cmd.c_str()) != 0) {
        // Nothing more to do: the directory is temporary.
      }
    }
  }
};

Cluster& TheCluster() {
  static Cluster cluster;
  return cluster;
}

std::string ReadEnvFile(const std::string& path, const std::string& key) {
  std::ifstream in(path);
  std::string line;
  const std::string prefix = "export " + key + "=";
  while (std::getline(in, line)) {
    if (line.rfind(prefix, 0) == 0) return line.substr(prefix.size());
  }
  return "";
}

void Start(Cluster* c) {
  const char* uri = std::getenv("REACQ_TEST_PG_URI");
  if (uri != nullptr && uri[0] != '\0') {
    c->uri = uri;
    const char* dir = std::getenv("REACQ_TEST_PG_DIR");
    c->dir = dir ? dir : "";
    return;
  }
  std::string pattern = (std::filesystem::temp_directory_path() / "reacq-pg-XXXXXX").string();
  if (mkdtemp(pattern.data()) == nullptr) {
    c->why = "cannot make a temporary directory for PostgreSQL";
    return;
  }
  const std::string cmd = "bash '" + PgScript() + "' start '" + pattern + "' >&2";
  if (std::system(cmd.c_str()) != 0) {
    c->why =
        "PostgreSQL could not be installed or started (tests/pg/start-pg.sh start failed; "
        "see its messages above)";
    std::filesystem::remove_all(pattern);
    return;
  }
  c->own = true;
  c->dir = pattern;
  c->uri = ReadEnvFile(pattern + "/env", "REACQ_TEST_PG_URI");
  if (c->uri.empty()) c->why = "tests/pg/start-pg.sh wrote no REACQ_TEST_PG_URI";
}

// postgresql://user@host:port/db -> the same with another database.
std::string WithDatabase(const std::string& uri, const std::string& db) {
  const size_t scheme = uri.find("://");
  const size_t slash = uri.find('/', scheme + 3);
  const size_t query = uri.find('?', scheme + 3);
  std::string base = slash == std::string::npos ? uri.substr(0, query) : uri.substr(0, slash);
  return base + "/" + db + (query == std::string::npos ? "" : uri.substr(query));
}

}  // namespace

std::string PgScript() { return std::string(REACQ_SOURCE_DIR) + "/tests/pg/start-pg.sh"; }

std::string PgAdminUri(std::string* why) {
  Cluster& c = TheCluster();
  std::call_once(c.once, [&] { Start(&c); });
  if (why) *why = c.why;
  return c.uri;
}

std::string PgClusterDir() {
  PgAdminUri(nullptr);
  return TheCluster().dir;
}

PgDatabase::PgDatabase() {
  admin_ = PgAdminUri(&why_);
  if (admin_.empty()) return;
  static std::atomic<int> counter{0};
  std::random_device rd;
  name_ = "reacq_test_" + std::to_string(getpid()) + "_" + std::to_string(counter++) + "_" +
          std::to_string(rd() % 1000000);
  try {
    pqxx::connection c(admin_);
    pqxx::nontransaction tx(c);
    tx.exec("CREATE DATABASE " + name_);
    uri_ = WithDatabase(admin_, name_);
  } catch (const std::exception& e) {
    why_ = std::string("cannot create a test database: ") + e.what();
    uri_.clear();
  }
}

PgDatabase::~PgDatabase() {
  if (uri_.empty()) return;
  try {
    pqxx::connection c(admin_);
    pqxx::nontransaction tx(c);
    tx.exec("DROP DATABASE IF EXISTS " + name_ + " WITH (FORCE)");
  } catch (const std::exception&) {
    // The cluster is temporary.
  }
}

void PgDatabase::Exec(const std::string& sql) const {
  pqxx::connection c(uri_);
  pqxx::work tx(c);
  tx.exec(sql);
  tx.commit();
}

int64_t PgDatabase::QueryInt(const std::string& sql) const {
  pqxx::connection c(uri_);
  pqxx::work tx(c);
  return tx.exec1(sql)[0].as<int64_t>();
}

}  // namespace reacq::testing
