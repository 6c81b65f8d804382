#ifndef PANOLOC_STORAGE_MODEL_STORE_H_
#define PANOLOC_STORAGE_MODEL_STORE_H_

#include <cstdint>
#include <functional>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <string_view>

#include "storage/records.h"
#include "storage/status.h"

namespace panoloc::storage {

namespace internal {
class Database;
}

// The model library of one robot: the current colour calibration, the learned spots and the
// memorised targets, in one SQLite database file (docs/storage.md). Every change is one
// transaction: after a crash or power loss a change is either all there or not at all. A
// corrupt row is reported (kDataLoss naming it) and never takes the others with it.
//
// Thread-safe: calls are serialised by an internal mutex. Two processes may open the same file;
// SQLite's locking serialises their writes (a writer waits up to Options::busy_timeout_ms).
class ModelStore {
 public:
  // The schema this panoloc writes. A database with a higher version is refused; a lower one is
  // migrated when opened.
  static constexpr int kSchemaVersion = 1;
  // PRAGMA application_id of a panoloc database ("PNLC").
  static constexpr int32_t kApplicationId = 0x504E4C43;

  enum class WriteMode {
    kInsertOrReplace,  // replace a record of the same name
    kInsertOnly,       // kAlreadyExists when the name is taken
  };

  struct Options {
    // Create the file (and the schema) when it does not exist; otherwise kNotFound.
    bool create_if_missing = true;
    // How long a write waits for another process's lock before failing with
    // kFailedPrecondition, milliseconds.
    int busy_timeout_ms = 5000;
    // Test hook for crash and failure tests. Called inside every write transaction after all
    // its statements ran and right before COMMIT with the operation's name ("PutSpot",
    // "RenameSpot", ...), and by ExportSpot with "ExportSpot:before_rename" once the temporary
    // file is complete. A non-OK result aborts the operation (rolled back) and is returned.
    std::function<Status(std::string_view point)> fault_hook_for_testing;
    // Bytes kept in a reserve file next to the database (`path`.reserve) so that forgetting
    // works on a full disk: when a forget fails, the reserve is deleted and the forget retried
    // (docs/storage.md, "Full disk"). The reserve is made again when the store opens. 0: none.
    size_t reserve_bytes = size_t{2} << 20;
  };

  // Opens or creates the database at `path`. Errors: kNotFound (missing and not
  // create_if_missing), kFailedPrecondition (written by a newer panoloc: the message names both
  // schema versions; another application's database; locked), kDataLoss (not an SQLite file or
  // corrupt), kInternal.
  static StatusOr<std::unique_ptr<ModelStore>> Open(const std::string& path,
                                                    const Options& options);
  static StatusOr<std::unique_ptr<ModelStore>> Open(const std::string& path) {
    return Open(path, Options());
  }
  ~ModelStore();
  ModelStore(const ModelStore&) = delete;
  ModelStore& operator=(const ModelStore&) = delete;

  const std::string& path() const { return path_; }

  // --- Colour calibration. Only the latest is kept: spots are learned against it, and an
  // older table is of no use without the models learned with it.
  // kInvalidArgument when calibration fails Validate (e.g. an empty table).
  Status SaveColorTable(const Calibration& calibration);
  // kNotFound before the first calibration; kDataLoss when the stored row is corrupt.
  StatusOr<Calibration> LoadColorTable();

  // --- Spots.
  // kInvalidArgument naming the field when the spot fails Validate; kAlreadyExists in
  // kInsertOnly mode when the name is taken.
  Status PutSpot(const Spot& spot, WriteMode mode = WriteMode::kInsertOrReplace);
  // kNotFound; kDataLoss naming the spot when its row is corrupt.
  StatusOr<Spot> GetSpot(const std::string& name);
  // All spots that read back intact, and the corrupt ones separately. Fails as a whole only when
  // the database itself cannot be read.
  StatusOr<SpotListing> ListSpots();
  // kNotFound (no `old_name`), kAlreadyExists (`new_name` taken), kInvalidArgument (bad
  // `new_name`). Renaming to the same name is a no-op. Targets' confidences for the spot follow
  // the new name (in the same transaction).
  Status RenameSpot(const std::string& old_name, const std::string& new_name);
  // kNotFound. Works on a corrupt row too, and on a full disk (see Options::reserve_bytes). The
  // spot's confidence is removed from every target (in the same transaction), so a later spot of
  // the same name is not mistaken for it.
  Status ForgetSpot(const std::string& name);

  // --- Targets. Same rules as for spots.
  Status PutTarget(const Target& target, WriteMode mode = WriteMode::kInsertOrReplace);
  StatusOr<Target> GetTarget(const std::string& name);
  StatusOr<TargetListing> ListTargets();
  Status RenameTarget(const std::string& old_name, const std::string& new_name);
  Status ForgetTarget(const std::string& name);

  // --- Export and import of one spot as a file (storage/spot_file.h).
  // Writes spot `name` to `path` atomically (replacing an existing file). kNotFound, kDataLoss
  // (corrupt row), kInternal (I/O).
  Status ExportSpot(const std::string& name, const std::string& path);
  // The same file image, for sending over the API.
  StatusOr<std::string> ExportSpotBytes(const std::string& name);
  // Reads a spot file, checks magic, version and checksum, and stores the spot under its own
  // name or `new_name`. Never replaces an existing spot: kAlreadyExists naming it (import with
  // another name, or forget the old one first). Returns the name stored. File errors as
  // DecodeSpotFile; kNotFound when `path` does not exist.
  StatusOr<std::string> ImportSpot(const std::string& path,
                                   const std::optional<std::string>& new_name = std::nullopt);
  // The same from a file image; `source` names it in messages.
  StatusOr<std::string> ImportSpotBytes(std::string_view bytes,
                                        const std::optional<std::string>& new_name = std::nullopt,
                                        std::string_view source = "spot file");

 private:
  ModelStore(std::string path, Options options, std::unique_ptr<internal::Database> db);

  Status Hook(std::string_view point) const;
  StatusOr<Spot> GetSpotLocked(const std::string& name);
  Status PutSpotLocked(const Spot& spot, WriteMode mode, std::string_view operation);
  // Rewrites every target's confidences inside the caller's transaction: renames `old_name` to
  // `*new_name`, or removes it when `new_name` is empty.
  Status UpdateTargetsForSpot(const std::string& old_name,
                              const std::optional<std::string>& new_name);
  Status RenameRow(const char* table, const char* what, const std::string& old_name,
                   const std::string& new_name, bool is_spot);
  Status ForgetRow(const char* table, const char* what, const std::string& name, bool is_spot);
  Status ForgetRowOnce(const char* table, const char* what, const std::string& name, bool is_spot);
  // Creates the reserve file when it is missing (best effort: a full disk leaves it missing).
  void MakeReserve();
  std::string reserve_path() const { return path_ + ".reserve"; }

  const std::string path_;
  const Options options_;
  std::mutex mu_;
  std::unique_ptr<internal::Database> db_;
};

}  // namespace panoloc::storage

#endif  // PANOLOC_STORAGE_MODEL_STORE_H_
