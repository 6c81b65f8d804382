#ifndef PANOLOC_STORAGE_INTERNAL_SQLITE_H_
#define PANOLOC_STORAGE_INTERNAL_SQLITE_H_

// Thin RAII wrappers over the SQLite C API, returning Status instead of result codes.

#include <sqlite3.h>

#include <cstdint>
#include <memory>
#include <string>
#include <string_view>

#include "storage/status.h"

namespace panoloc::storage::internal {

// Maps an SQLite result code to a Status: CORRUPT/NOTADB -> kDataLoss, CONSTRAINT ->
// kAlreadyExists, BUSY/LOCKED/READONLY/PERM/CANTOPEN -> kFailedPrecondition, others ->
// kInternal. The message is "`what`: <sqlite message> (SQLite code N)".
Status SqliteError(int rc, sqlite3* db, std::string_view what);

class Statement {
 public:
  Statement() = default;
  Statement(Statement&&) noexcept;
  Statement& operator=(Statement&&) noexcept;
  Statement(const Statement&) = delete;
  Statement& operator=(const Statement&) = delete;
  ~Statement();

  // Parameters are 1-based, as in SQLite.
  Status BindInt64(int index, int64_t value);
  Status BindDouble(int index, double value);
  // The bytes are copied (SQLITE_TRANSIENT).
  Status BindText(int index, std::string_view text);
  Status BindBlob(int index, std::string_view bytes);

  // One step: true when a row is available, false when the statement is done.
  StatusOr<bool> Step();
  // Steps until done (for statements that return no rows).
  Status Run();
  Status Reset();

  // Columns are 0-based. Type conversions follow SQLite's rules.
  int ColumnType(int column) const;
  int64_t ColumnInt64(int column) const;
  double ColumnDouble(int column) const;
  std::string ColumnText(int column) const;
  std::string ColumnBlob(int column) const;

 private:
  friend class Database;
  Statement(sqlite3_stmt* stmt, sqlite3* db, std::string sql);
  Status BindResult(int rc, int index);

  sqlite3_stmt* stmt_ = nullptr;
  sqlite3* db_ = nullptr;
  std::string sql_;
};

// One connection. Closed by the destructor (after its statements are gone).
class Database {
 public:
  Database() = default;
  Database(Database&&) noexcept;
  Database& operator=(Database&&) noexcept;
  Database(const Database&) = delete;
  Database& operator=(const Database&) = delete;
  ~Database();

  // `flags` as for sqlite3_open_v2 (SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE ...). Extended
  // result codes are turned on.
  static StatusOr<Database> Open(const std::string& path, int flags);

  // Runs one or more statements that return no rows we need.
  Status Exec(const std::string& sql);
  StatusOr<Statement> Prepare(const std::string& sql);
  // Runs a single-value query, e.g. "PRAGMA user_version".
  StatusOr<int64_t> QueryInt64(const std::string& sql);
  StatusOr<std::string> QueryText(const std::string& sql);

  // Rows changed by the last INSERT, UPDATE or DELETE.
  int64_t Changes() const;
  sqlite3* get() const { return db_; }

 private:
  sqlite3* db_ = nullptr;
};

// BEGIN IMMEDIATE ... COMMIT; rolled back by the destructor unless committed, so that an early
// return leaves nothing behind.
class Transaction {
 public:
  static StatusOr<Transaction> Begin(Database* db);
  Transaction(Transaction&&) noexcept;
  Transaction& operator=(Transaction&&) = delete;
  Transaction(const Transaction&) = delete;
  ~Transaction();

  Status Commit();

 private:
  explicit Transaction(Database* db) : db_(db) {}
  Database* db_ = nullptr;
  bool active_ = false;
};

}  // namespace panoloc::storage::internal

#endif  // PANOLOC_STORAGE_INTERNAL_SQLITE_H_
