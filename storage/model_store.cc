#include "storage/model_store.h"

#include <fcntl.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cstdio>
#include <utility>
#include <vector>

#include "proto/store.pb.h"
#include "storage/conversions.h"
#include "storage/internal/crc32.h"
#include "storage/internal/file_util.h"
#include "storage/internal/sqlite.h"
#include "storage/internal/status_macros.h"
#include "storage/spot_file.h"

namespace panoloc::storage {
namespace {

using internal::Crc32;
using internal::Database;
using internal::Statement;
using internal::Transaction;

// Schema migrations: kMigrations[i] takes a database from schema version i to i + 1. Each runs
// in one transaction together with the user_version bump. Add new versions at the end; never
// edit a published one.
struct Migration {
  int to_version;
  const char* sql;
};

constexpr Migration kMigrations[] = {
    {1, R"sql(
      -- The current colour calibration: at most one row (id 1). blob = StoredColorTable.
      CREATE TABLE color_tables (
        id INTEGER PRIMARY KEY CHECK (id = 1),
        created_time_us INTEGER NOT NULL,  -- caller's clock, microseconds
        format_version INTEGER NOT NULL,   -- StoredColorTable.format_version of blob
        blob BLOB NOT NULL,                -- serialized StoredColorTable
        crc32 INTEGER NOT NULL             -- CRC-32 (IEEE) of blob
      ) STRICT;

      -- Learned spots. model = StoredPanoramaModel.
      CREATE TABLE spots (
        name TEXT NOT NULL PRIMARY KEY,
        x_m REAL NOT NULL,                    -- metres, map frame
        y_m REAL NOT NULL,                    -- metres, map frame
        heading_reference_rad REAL NOT NULL,  -- radians CCW from map x, sector 0's direction
        self_confidence REAL NOT NULL,        -- (0, 1]
        created_time_us INTEGER NOT NULL,     -- caller's clock, microseconds
        model_format_version INTEGER NOT NULL,  -- StoredPanoramaModel.format_version of model
        model BLOB NOT NULL,                  -- serialized StoredPanoramaModel
        model_crc32 INTEGER NOT NULL          -- CRC-32 (IEEE) of model
      ) STRICT;

      -- Memorised targets. blob = StoredTarget with an empty name (the column is the name).
      CREATE TABLE targets (
        name TEXT NOT NULL PRIMARY KEY,
        created_time_us INTEGER NOT NULL,  -- caller's clock, microseconds
        format_version INTEGER NOT NULL,   -- StoredTarget.format_version of blob
        blob BLOB NOT NULL,                -- serialized StoredTarget
        crc32 INTEGER NOT NULL             -- CRC-32 (IEEE) of blob
      ) STRICT;

      PRAGMA application_id = 1347308611;
    )sql"},
};
static_assert(sizeof(kMigrations) / sizeof(kMigrations[0]) == ModelStore::kSchemaVersion,
              "one migration per schema version");
static_assert(ModelStore::kApplicationId == 1347308611, "keep the migration's PRAGMA in sync");

std::string Hex32(uint32_t v) {
  char buf[16];
  std::snprintf(buf, sizeof(buf), "0x%08x", v);
  return buf;
}

std::string Quoted(const std::string& name) { return "'" + name + "'"; }

Status Prefixed(const Status& s, const std::string& prefix) {
  if (s.ok()) return s;
  return {s.code, prefix + s.message};
}

// Checks a stored blob against its checksum column and version column. `what` names the row
// ("spot 'kitchen'").
Status CheckBlob(const std::string& what, const std::string& blob, int64_t stored_crc,
                 int64_t format_version, uint32_t known_version, const char* message_name) {
  if (format_version > static_cast<int64_t>(known_version)) {
    return FailedPreconditionError(what + " was stored with " + message_name + " format version " +
                                   std::to_string(format_version) +
                                   ", newer than this panoloc supports (up to " +
                                   std::to_string(known_version) + ")");
  }
  const uint32_t actual = Crc32(blob);
  if (stored_crc != static_cast<int64_t>(actual)) {
    return DataLossError(
        what + " is corrupt: checksum mismatch (stored " +
        (stored_crc >= 0 && stored_crc <= 0xFFFFFFFFll ? Hex32(static_cast<uint32_t>(stored_crc))
                                                       : std::to_string(stored_crc)) +
        ", computed " + Hex32(actual) + " over " + std::to_string(blob.size()) + " bytes)");
  }
  return OkStatus();
}

// A decoding error of stored content: invalid content is data loss; a newer version stays a
// failed precondition.
Status AsStoredError(const Status& s, const std::string& what) {
  if (s.code == StatusCode::kInvalidArgument) {
    return DataLossError(what + " is corrupt: " + s.message);
  }
  return Prefixed(s, what + ": ");
}

constexpr char kSpotColumns[] =
    "name, x_m, y_m, heading_reference_rad, self_confidence, created_time_us, "
    "model_format_version, model, model_crc32";

StatusOr<Spot> DecodeSpotRow(const Statement& row) {
  const std::string name = row.ColumnText(0);
  const std::string what = "spot " + Quoted(name);
  const std::string blob = row.ColumnBlob(7);
  PANOLOC_RETURN_IF_ERROR(CheckBlob(what, blob, row.ColumnInt64(8), row.ColumnInt64(6),
                                    kPanoramaModelFormatVersion, "model"));
  proto::StoredSpot stored;
  stored.set_format_version(kSpotFormatVersion);
  stored.set_name(name);
  stored.set_x_m(row.ColumnDouble(1));
  stored.set_y_m(row.ColumnDouble(2));
  stored.set_heading_reference_rad(row.ColumnDouble(3));
  stored.set_self_confidence(row.ColumnDouble(4));
  stored.set_created_time_us(row.ColumnInt64(5));
  if (!stored.mutable_model()->ParseFromString(blob)) {
    return DataLossError(what + " is corrupt: its model blob (" + std::to_string(blob.size()) +
                         " bytes) does not parse as a StoredPanoramaModel");
  }
  if (static_cast<int64_t>(stored.model().format_version()) != row.ColumnInt64(6)) {
    return DataLossError(what + " is corrupt: model format version " +
                         std::to_string(stored.model().format_version()) +
                         " disagrees with the row's " + std::to_string(row.ColumnInt64(6)));
  }
  Spot spot;
  PANOLOC_RETURN_IF_ERROR(AsStoredError(FromProto(stored, &spot), what));
  return spot;
}

constexpr char kTargetColumns[] = "name, created_time_us, format_version, blob, crc32";

StatusOr<Target> DecodeTargetRow(const Statement& row) {
  const std::string name = row.ColumnText(0);
  const std::string what = "target " + Quoted(name);
  const std::string blob = row.ColumnBlob(3);
  PANOLOC_RETURN_IF_ERROR(CheckBlob(what, blob, row.ColumnInt64(4), row.ColumnInt64(2),
                                    kTargetFormatVersion, "StoredTarget"));
  proto::StoredTarget stored;
  if (!stored.ParseFromString(blob)) {
    return DataLossError(what + " is corrupt: its blob (" + std::to_string(blob.size()) +
                         " bytes) does not parse as a StoredTarget");
  }
  if (static_cast<int64_t>(stored.format_version()) != row.ColumnInt64(2)) {
    return DataLossError(what + " is corrupt: format version " +
                         std::to_string(stored.format_version()) + " disagrees with the row's " +
                         std::to_string(row.ColumnInt64(2)));
  }
  stored.set_name(name);
  Target target;
  PANOLOC_RETURN_IF_ERROR(AsStoredError(FromProto(stored, &target), what));
  return target;
}

// The blob stored for a target: StoredTarget without the name (the column holds it).
std::string TargetBlob(const Target& target) {
  proto::StoredTarget p = ToProto(target);
  p.clear_name();
  std::string blob;
  p.SerializeToString(&blob);
  return blob;
}

Status WriteTargetRow(Database* db, const Target& target, ModelStore::WriteMode mode) {
  const std::string blob = TargetBlob(target);
  std::string sql =
      "INSERT INTO targets (name, created_time_us, format_version, blob, crc32) "
      "VALUES (?1, ?2, ?3, ?4, ?5)";
  if (mode == ModelStore::WriteMode::kInsertOrReplace) {
    sql +=
        " ON CONFLICT (name) DO UPDATE SET created_time_us = excluded.created_time_us, "
        "format_version = excluded.format_version, blob = excluded.blob, crc32 = excluded.crc32";
  }
  StatusOr<Statement> stmt = db->Prepare(sql);
  if (!stmt.ok()) return stmt.status();
  PANOLOC_RETURN_IF_ERROR(stmt->BindText(1, target.name));
  PANOLOC_RETURN_IF_ERROR(stmt->BindInt64(2, target.created_time_us));
  PANOLOC_RETURN_IF_ERROR(stmt->BindInt64(3, kTargetFormatVersion));
  PANOLOC_RETURN_IF_ERROR(stmt->BindBlob(4, blob));
  PANOLOC_RETURN_IF_ERROR(stmt->BindInt64(5, Crc32(blob)));
  Status s = stmt->Run();
  if (s.code == StatusCode::kAlreadyExists) {
    return AlreadyExistsError("a target named " + Quoted(target.name) + " already exists");
  }
  return s;
}

// Opening: checks the file is panoloc's and not newer, sets the connection up, migrates.
Status Prepare(Database* db, const std::string& path) {
  StatusOr<int64_t> app_id = db->QueryInt64("PRAGMA application_id");
  if (!app_id.ok()) {
    if (app_id.status().code == StatusCode::kDataLoss) {
      return DataLossError("'" + path + "' is not a panoloc database: " + app_id.status().message);
    }
    return Prefixed(app_id.status(), "reading '" + path + "': ");
  }
  StatusOr<int64_t> version = db->QueryInt64("PRAGMA user_version");
  if (!version.ok()) return Prefixed(version.status(), "reading '" + path + "': ");
  StatusOr<int64_t> objects = db->QueryInt64("SELECT count(*) FROM sqlite_schema");
  if (!objects.ok()) return Prefixed(objects.status(), "reading '" + path + "': ");

  if (*app_id != ModelStore::kApplicationId) {
    if (*app_id != 0) {
      return FailedPreconditionError(
          "'" + path + "' is an SQLite database of another " + "application (application_id " +
          Hex32(static_cast<uint32_t>(*app_id)) + "), not a panoloc database");
    }
    if (*version != 0 || *objects != 0) {
      return FailedPreconditionError("'" + path + "' is an SQLite database but not a panoloc " +
                                     "database (no panoloc application_id)");
    }
  }
  if (*version > ModelStore::kSchemaVersion) {
    return FailedPreconditionError(
        "database '" + path + "' has schema version " + std::to_string(*version) +
        ", written by a newer panoloc; this panoloc supports schema versions up to " +
        std::to_string(ModelStore::kSchemaVersion) +
        ". Refusing to open it; upgrade panoloc or use another database file");
  }
  if (*version < 0) {
    return FailedPreconditionError("database '" + path + "' has a negative schema version " +
                                   std::to_string(*version));
  }

  StatusOr<std::string> mode = db->QueryText("PRAGMA journal_mode = WAL");
  if (!mode.ok()) return Prefixed(mode.status(), "setting up '" + path + "': ");
  if (*mode != "wal") {
    return FailedPreconditionError("database '" + path + "' cannot use WAL mode (journal mode " +
                                   "is '" + *mode + "')");
  }
  PANOLOC_RETURN_IF_ERROR(db->Exec("PRAGMA synchronous = FULL"));
  PANOLOC_RETURN_IF_ERROR(db->Exec("PRAGMA foreign_keys = ON"));

  for (const Migration& m : kMigrations) {
    if (*version >= m.to_version) continue;
    StatusOr<Transaction> txn = Transaction::Begin(db);
    if (!txn.ok()) return Prefixed(txn.status(), "migrating '" + path + "': ");
    // Another process may have migrated while we waited for the lock.
    StatusOr<int64_t> now = db->QueryInt64("PRAGMA user_version");
    if (!now.ok()) return now.status();
    if (*now < m.to_version) {
      if (*now != m.to_version - 1) {
        return InternalError("database '" + path + "' is at schema version " +
                             std::to_string(*now) + ", expected " +
                             std::to_string(m.to_version - 1) + " before migrating");
      }
      PANOLOC_RETURN_IF_ERROR(Prefixed(db->Exec(m.sql), "migrating '" + path + "' to version " +
                                                            std::to_string(m.to_version) + ": "));
      PANOLOC_RETURN_IF_ERROR(db->Exec("PRAGMA user_version = " + std::to_string(m.to_version)));
    }
    PANOLOC_RETURN_IF_ERROR(txn->Commit());
    version = m.to_version;
  }
  return OkStatus();
}

}  // namespace

// ---------------------------------------------------------------------------- open / close

ModelStore::ModelStore(std::string path, Options options, std::unique_ptr<Database> db)
    : path_(std::move(path)), options_(std::move(options)), db_(std::move(db)) {}

ModelStore::~ModelStore() = default;

StatusOr<std::unique_ptr<ModelStore>> ModelStore::Open(const std::string& path,
                                                       const Options& options) {
  if (path.empty()) return InvalidArgumentError("database path is empty");
  if (!options.create_if_missing && ::access(path.c_str(), F_OK) != 0) {
    return NotFoundError("no database '" + path + "'");
  }
  // SQLite would take an empty file for a new database and initialise it: a library truncated
  // by a failing disk or a mistaken `> models.db` would silently become an empty one.
  if (struct stat st{}; ::stat(path.c_str(), &st) == 0) {
    if (!S_ISREG(st.st_mode)) return FailedPreconditionError("'" + path + "' is not a file");
    if (st.st_size == 0) {
      return DataLossError("'" + path +
                           "' is empty (0 bytes), not a panoloc database; refusing to initialise "
                           "it. Restore it from a backup, or delete it to start an empty library");
    }
  }
  int flags = SQLITE_OPEN_READWRITE | SQLITE_OPEN_NOMUTEX;
  if (options.create_if_missing) flags |= SQLITE_OPEN_CREATE;
  StatusOr<Database> db = Database::Open(path, flags);
  if (!db.ok()) return db.status();
  sqlite3_busy_timeout(db->get(), std::max(0, options.busy_timeout_ms));
  PANOLOC_RETURN_IF_ERROR(Prepare(&*db, path));
  std::unique_ptr<ModelStore> store(
      new ModelStore(path, options, std::make_unique<Database>(std::move(*db))));
  store->MakeReserve();
  return store;
}

Status ModelStore::Hook(std::string_view point) const {
  if (!options_.fault_hook_for_testing) return OkStatus();
  return options_.fault_hook_for_testing(point);
}

// ---------------------------------------------------------------------------- colour table

Status ModelStore::SaveColorTable(const Calibration& calibration) {
  PANOLOC_RETURN_IF_ERROR(Validate(calibration));
  std::string blob;
  ToProto(calibration).SerializeToString(&blob);
  std::lock_guard<std::mutex> lock(mu_);
  StatusOr<Transaction> txn = Transaction::Begin(db_.get());
  if (!txn.ok()) return txn.status();
  StatusOr<Statement> stmt = db_->Prepare(
      "INSERT OR REPLACE INTO color_tables (id, created_time_us, format_version, blob, crc32) "
      "VALUES (1, ?1, ?2, ?3, ?4)");
  if (!stmt.ok()) return stmt.status();
  PANOLOC_RETURN_IF_ERROR(stmt->BindInt64(1, calibration.created_time_us));
  PANOLOC_RETURN_IF_ERROR(stmt->BindInt64(2, kColorTableFormatVersion));
  PANOLOC_RETURN_IF_ERROR(stmt->BindBlob(3, blob));
  PANOLOC_RETURN_IF_ERROR(stmt->BindInt64(4, Crc32(blob)));
  PANOLOC_RETURN_IF_ERROR(stmt->Run());
  PANOLOC_RETURN_IF_ERROR(Hook("SaveColorTable"));
  return txn->Commit();
}

StatusOr<Calibration> ModelStore::LoadColorTable() {
  std::lock_guard<std::mutex> lock(mu_);
  StatusOr<Statement> stmt =
      db_->Prepare("SELECT format_version, blob, crc32 FROM color_tables WHERE id = 1");
  if (!stmt.ok()) return stmt.status();
  StatusOr<bool> row = stmt->Step();
  if (!row.ok()) return row.status();
  if (!*row) return NotFoundError("no colour table stored (not calibrated yet)");
  const std::string what = "the stored colour table";
  const std::string blob = stmt->ColumnBlob(1);
  PANOLOC_RETURN_IF_ERROR(CheckBlob(what, blob, stmt->ColumnInt64(2), stmt->ColumnInt64(0),
                                    kColorTableFormatVersion, "StoredColorTable"));
  proto::StoredColorTable stored;
  if (!stored.ParseFromString(blob)) {
    return DataLossError(what + " is corrupt: its blob (" + std::to_string(blob.size()) +
                         " bytes) does not parse as a StoredColorTable");
  }
  Calibration calibration;
  PANOLOC_RETURN_IF_ERROR(AsStoredError(FromProto(stored, &calibration), what));
  return calibration;
}

// ---------------------------------------------------------------------------- spots

Status ModelStore::PutSpot(const Spot& spot, WriteMode mode) {
  std::lock_guard<std::mutex> lock(mu_);
  return PutSpotLocked(spot, mode, "PutSpot");
}

Status ModelStore::PutSpotLocked(const Spot& spot, WriteMode mode, std::string_view operation) {
  PANOLOC_RETURN_IF_ERROR(Validate(spot));
  std::string blob;
  ToProto(spot.model).SerializeToString(&blob);
  StatusOr<Transaction> txn = Transaction::Begin(db_.get());
  if (!txn.ok()) return txn.status();
  std::string sql = std::string("INSERT INTO spots (") + kSpotColumns +
                    ") VALUES (?1, ?2, ?3, ?4, ?5, ?6, ?7, ?8, ?9)";
  if (mode == WriteMode::kInsertOrReplace) {
    sql +=
        " ON CONFLICT (name) DO UPDATE SET x_m = excluded.x_m, y_m = excluded.y_m, "
        "heading_reference_rad = excluded.heading_reference_rad, "
        "self_confidence = excluded.self_confidence, created_time_us = excluded.created_time_us, "
        "model_format_version = excluded.model_format_version, model = excluded.model, "
        "model_crc32 = excluded.model_crc32";
  }
  StatusOr<Statement> stmt = db_->Prepare(sql);
  if (!stmt.ok()) return stmt.status();
  PANOLOC_RETURN_IF_ERROR(stmt->BindText(1, spot.name));
  PANOLOC_RETURN_IF_ERROR(stmt->BindDouble(2, spot.learned.position.x()));
  PANOLOC_RETURN_IF_ERROR(stmt->BindDouble(3, spot.learned.position.y()));
  PANOLOC_RETURN_IF_ERROR(stmt->BindDouble(4, spot.heading_reference_rad));
  PANOLOC_RETURN_IF_ERROR(stmt->BindDouble(5, spot.learned.self_confidence));
  PANOLOC_RETURN_IF_ERROR(stmt->BindInt64(6, spot.created_time_us));
  PANOLOC_RETURN_IF_ERROR(stmt->BindInt64(7, kPanoramaModelFormatVersion));
  PANOLOC_RETURN_IF_ERROR(stmt->BindBlob(8, blob));
  PANOLOC_RETURN_IF_ERROR(stmt->BindInt64(9, Crc32(blob)));
  Status s = stmt->Run();
  if (s.code == StatusCode::kAlreadyExists) {
    return AlreadyExistsError("a spot named " + Quoted(spot.name) + " already exists");
  }
  PANOLOC_RETURN_IF_ERROR(s);
  PANOLOC_RETURN_IF_ERROR(Hook(operation));
  return txn->Commit();
}

StatusOr<Spot> ModelStore::GetSpot(const std::string& name) {
  std::lock_guard<std::mutex> lock(mu_);
  return GetSpotLocked(name);
}

StatusOr<Spot> ModelStore::GetSpotLocked(const std::string& name) {
  StatusOr<Statement> stmt =
      db_->Prepare(std::string("SELECT ") + kSpotColumns + " FROM spots WHERE name = ?1");
  if (!stmt.ok()) return stmt.status();
  PANOLOC_RETURN_IF_ERROR(stmt->BindText(1, name));
  StatusOr<bool> row = stmt->Step();
  if (!row.ok()) return row.status();
  if (!*row) return NotFoundError("no spot named " + Quoted(name));
  return DecodeSpotRow(*stmt);
}

StatusOr<SpotListing> ModelStore::ListSpots() {
  std::lock_guard<std::mutex> lock(mu_);
  StatusOr<Statement> stmt =
      db_->Prepare(std::string("SELECT ") + kSpotColumns + " FROM spots ORDER BY name");
  if (!stmt.ok()) return stmt.status();
  SpotListing listing;
  for (;;) {
    StatusOr<bool> row = stmt->Step();
    if (!row.ok()) return Prefixed(row.status(), "listing spots: ");
    if (!*row) break;
    StatusOr<Spot> spot = DecodeSpotRow(*stmt);
    if (spot.ok()) {
      listing.spots.push_back(std::move(*spot));
    } else {
      listing.corrupt.push_back({stmt->ColumnText(0), spot.status()});
    }
  }
  return listing;
}

Status ModelStore::UpdateTargetsForSpot(const std::string& old_name,
                                        const std::optional<std::string>& new_name) {
  std::vector<Target> changed;
  {
    StatusOr<Statement> stmt =
        db_->Prepare(std::string("SELECT ") + kTargetColumns + " FROM targets ORDER BY name");
    if (!stmt.ok()) return stmt.status();
    for (;;) {
      StatusOr<bool> row = stmt->Step();
      if (!row.ok()) return row.status();
      if (!*row) break;
      StatusOr<Target> target = DecodeTargetRow(*stmt);
      if (!target.ok()) continue;  // a corrupt target stays as it is; listing reports it
      std::vector<SpotConfidence>& c = target->confidences;
      const auto is_old = [&](const SpotConfidence& e) { return e.spot_name == old_name; };
      const auto it = std::find_if(c.begin(), c.end(), is_old);
      if (it == c.end()) continue;
      if (new_name) {
        const double value = it->confidence;
        // A stale entry under the new name (from a spot forgotten earlier) is superseded.
        std::erase_if(c, [&](const SpotConfidence& e) {
          return e.spot_name == *new_name || e.spot_name == old_name;
        });
        c.push_back({*new_name, value});
      } else {
        std::erase_if(c, is_old);
      }
      changed.push_back(std::move(*target));
    }
  }
  for (const Target& target : changed) {
    PANOLOC_RETURN_IF_ERROR(WriteTargetRow(db_.get(), target, WriteMode::kInsertOrReplace));
  }
  return OkStatus();
}

Status ModelStore::RenameRow(const char* table, const char* what, const std::string& old_name,
                             const std::string& new_name, bool is_spot) {
  PANOLOC_RETURN_IF_ERROR(ValidateName(new_name, (std::string("new ") + what + " name").c_str()));
  std::lock_guard<std::mutex> lock(mu_);
  StatusOr<Transaction> txn = Transaction::Begin(db_.get());
  if (!txn.ok()) return txn.status();
  {
    StatusOr<Statement> stmt =
        db_->Prepare(std::string("SELECT 1 FROM ") + table + " WHERE name = ?1");
    if (!stmt.ok()) return stmt.status();
    PANOLOC_RETURN_IF_ERROR(stmt->BindText(1, old_name));
    StatusOr<bool> row = stmt->Step();
    if (!row.ok()) return row.status();
    if (!*row) return NotFoundError(std::string("no ") + what + " named " + Quoted(old_name));
  }
  if (old_name == new_name) return OkStatus();
  {
    StatusOr<Statement> stmt =
        db_->Prepare(std::string("UPDATE ") + table + " SET name = ?1 WHERE name = ?2");
    if (!stmt.ok()) return stmt.status();
    PANOLOC_RETURN_IF_ERROR(stmt->BindText(1, new_name));
    PANOLOC_RETURN_IF_ERROR(stmt->BindText(2, old_name));
    Status s = stmt->Run();
    if (s.code == StatusCode::kAlreadyExists) {
      return AlreadyExistsError(std::string("cannot rename ") + what + " " + Quoted(old_name) +
                                ": a " + what + " named " + Quoted(new_name) + " already exists");
    }
    PANOLOC_RETURN_IF_ERROR(s);
  }
  if (is_spot) PANOLOC_RETURN_IF_ERROR(UpdateTargetsForSpot(old_name, new_name));
  PANOLOC_RETURN_IF_ERROR(Hook(is_spot ? "RenameSpot" : "RenameTarget"));
  return txn->Commit();
}

Status ModelStore::ForgetRow(const char* table, const char* what, const std::string& name,
                             bool is_spot) {
  Status s = ForgetRowOnce(table, what, name, is_spot);
  // A full disk (SQLite reports it as an internal error): give the reserve up and try again.
  if (s.code == StatusCode::kInternal && ::unlink(reserve_path().c_str()) == 0) {
    std::fprintf(stderr, "panoloc: %s; deleted the reserve file %s to free space and retrying\n",
                 s.message.c_str(), reserve_path().c_str());
    s = ForgetRowOnce(table, what, name, is_spot);
  }
  return s;
}

void ModelStore::MakeReserve() {
  if (options_.reserve_bytes == 0 || ::access(reserve_path().c_str(), F_OK) == 0) return;
  const std::string tmp = reserve_path() + ".tmp";
  const int fd = ::open(tmp.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
  if (fd < 0) return;
  const bool ok =
      ::posix_fallocate(fd, 0, static_cast<off_t>(options_.reserve_bytes)) == 0 && ::fsync(fd) == 0;
  ::close(fd);
  if (!ok || ::rename(tmp.c_str(), reserve_path().c_str()) != 0) ::unlink(tmp.c_str());
}

Status ModelStore::ForgetRowOnce(const char* table, const char* what, const std::string& name,
                                 bool is_spot) {
  std::lock_guard<std::mutex> lock(mu_);
  StatusOr<Transaction> txn = Transaction::Begin(db_.get());
  if (!txn.ok()) return txn.status();
  {
    StatusOr<Statement> stmt =
        db_->Prepare(std::string("DELETE FROM ") + table + " WHERE name = ?1");
    if (!stmt.ok()) return stmt.status();
    PANOLOC_RETURN_IF_ERROR(stmt->BindText(1, name));
    PANOLOC_RETURN_IF_ERROR(stmt->Run());
  }
  if (db_->Changes() == 0) {
    return NotFoundError(std::string("no ") + what + " named " + Quoted(name));
  }
  if (is_spot) PANOLOC_RETURN_IF_ERROR(UpdateTargetsForSpot(name, std::nullopt));
  PANOLOC_RETURN_IF_ERROR(Hook(is_spot ? "ForgetSpot" : "ForgetTarget"));
  return txn->Commit();
}

Status ModelStore::RenameSpot(const std::string& old_name, const std::string& new_name) {
  return RenameRow("spots", "spot", old_name, new_name, /*is_spot=*/true);
}

Status ModelStore::ForgetSpot(const std::string& name) {
  return ForgetRow("spots", "spot", name, /*is_spot=*/true);
}

// ---------------------------------------------------------------------------- targets

Status ModelStore::PutTarget(const Target& target, WriteMode mode) {
  PANOLOC_RETURN_IF_ERROR(Validate(target));
  std::lock_guard<std::mutex> lock(mu_);
  StatusOr<Transaction> txn = Transaction::Begin(db_.get());
  if (!txn.ok()) return txn.status();
  PANOLOC_RETURN_IF_ERROR(WriteTargetRow(db_.get(), target, mode));
  PANOLOC_RETURN_IF_ERROR(Hook("PutTarget"));
  return txn->Commit();
}

StatusOr<Target> ModelStore::GetTarget(const std::string& name) {
  std::lock_guard<std::mutex> lock(mu_);
  StatusOr<Statement> stmt =
      db_->Prepare(std::string("SELECT ") + kTargetColumns + " FROM targets WHERE name = ?1");
  if (!stmt.ok()) return stmt.status();
  PANOLOC_RETURN_IF_ERROR(stmt->BindText(1, name));
  StatusOr<bool> row = stmt->Step();
  if (!row.ok()) return row.status();
  if (!*row) return NotFoundError("no target named " + Quoted(name));
  return DecodeTargetRow(*stmt);
}

StatusOr<TargetListing> ModelStore::ListTargets() {
  std::lock_guard<std::mutex> lock(mu_);
  StatusOr<Statement> stmt =
      db_->Prepare(std::string("SELECT ") + kTargetColumns + " FROM targets ORDER BY name");
  if (!stmt.ok()) return stmt.status();
  TargetListing listing;
  for (;;) {
    StatusOr<bool> row = stmt->Step();
    if (!row.ok()) return Prefixed(row.status(), "listing targets: ");
    if (!*row) break;
    StatusOr<Target> target = DecodeTargetRow(*stmt);
    if (target.ok()) {
      listing.targets.push_back(std::move(*target));
    } else {
      listing.corrupt.push_back({stmt->ColumnText(0), target.status()});
    }
  }
  return listing;
}

Status ModelStore::RenameTarget(const std::string& old_name, const std::string& new_name) {
  return RenameRow("targets", "target", old_name, new_name, /*is_spot=*/false);
}

Status ModelStore::ForgetTarget(const std::string& name) {
  return ForgetRow("targets", "target", name, /*is_spot=*/false);
}

// ---------------------------------------------------------------------------- export / import

StatusOr<std::string> ModelStore::ExportSpotBytes(const std::string& name) {
  std::lock_guard<std::mutex> lock(mu_);
  StatusOr<Spot> spot = GetSpotLocked(name);
  if (!spot.ok()) return spot.status();
  return EncodeSpotFile(*spot);
}

Status ModelStore::ExportSpot(const std::string& name, const std::string& path) {
  StatusOr<std::string> bytes = ExportSpotBytes(name);
  if (!bytes.ok()) return bytes.status();
  return internal::WriteFileAtomically(path, *bytes,
                                       [this] { return Hook("ExportSpot:before_rename"); });
}

StatusOr<std::string> ModelStore::ImportSpot(const std::string& path,
                                             const std::optional<std::string>& new_name) {
  StatusOr<std::string> bytes = internal::ReadFileToString(path, kMaxSpotFileBytes);
  if (!bytes.ok()) return bytes.status();
  return ImportSpotBytes(*bytes, new_name, path);
}

StatusOr<std::string> ModelStore::ImportSpotBytes(std::string_view bytes,
                                                  const std::optional<std::string>& new_name,
                                                  std::string_view source) {
  StatusOr<Spot> spot = DecodeSpotFile(bytes, source);
  if (!spot.ok()) return spot.status();
  if (new_name) {
    PANOLOC_RETURN_IF_ERROR(ValidateName(*new_name, "new spot name"));
    spot->name = *new_name;
  }
  std::lock_guard<std::mutex> lock(mu_);
  Status s = PutSpotLocked(*spot, WriteMode::kInsertOnly, "ImportSpot");
  if (s.code == StatusCode::kAlreadyExists) {
    return AlreadyExistsError("cannot import '" + std::string(source) + "': a spot named " +
                              Quoted(spot->name) +
                              " already exists; import it under another name or forget the "
                              "existing spot first");
  }
  PANOLOC_RETURN_IF_ERROR(s);
  return spot->name;
}

}  // namespace panoloc::storage
