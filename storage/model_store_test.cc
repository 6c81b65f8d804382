#include "storage/model_store.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include "proto/store.pb.h"
#include "storage/conversions.h"
#include "storage/internal/crc32.h"
#include "storage/internal/sqlite.h"
#include "storage/spot_file.h"
#include "storage/testing/test_records.h"

namespace panoloc::storage {
namespace {

using ::testing::ElementsAre;
using testing::ExpectCalibrationsEqual;
using testing::ExpectSpotsEqual;
using ::testing::HasSubstr;
using testing::RandomCalibration;
using testing::RandomSpot;
using testing::RandomTarget;
using testing::TempDir;

std::vector<std::string> Names(const SpotListing& l) {
  std::vector<std::string> out;
  for (const Spot& s : l.spots) out.push_back(s.name);
  return out;
}

std::vector<std::string> Names(const TargetListing& l) {
  std::vector<std::string> out;
  for (const Target& t : l.targets) out.push_back(t.name);
  return out;
}

std::string ReadAll(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

void WriteAll(const std::string& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << bytes;
}

class ModelStoreTest : public ::testing::Test {
 protected:
  std::unique_ptr<ModelStore> OpenStore(ModelStore::Options options = {}) {
    StatusOr<std::unique_ptr<ModelStore>> store = ModelStore::Open(db_path_, options);
    EXPECT_TRUE(store.ok()) << store.status().ToString();
    if (!store.ok()) return nullptr;
    return std::move(*store);
  }

  // A raw connection for inspecting and damaging the file behind the store's back.
  internal::Database Raw() {
    StatusOr<internal::Database> db =
        internal::Database::Open(db_path_, SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE);
    EXPECT_TRUE(db.ok()) << db.status().ToString();
    return std::move(*db);
  }

  int64_t RawInt(const std::string& sql) {
    internal::Database db = Raw();
    StatusOr<int64_t> v = db.QueryInt64(sql);
    EXPECT_TRUE(v.ok()) << v.status().ToString();
    return v.ok() ? *v : -1;
  }

  // Replaces a blob column of one row, optionally fixing its checksum column so that only the
  // content checks can catch the damage.
  void SetBlob(const std::string& table, const std::string& blob_col, const std::string& crc_col,
               const std::string& name, const std::string& blob, bool fix_crc) {
    internal::Database db = Raw();
    std::string sql = "UPDATE " + table + " SET " + blob_col + " = ?1";
    if (fix_crc) sql += ", " + crc_col + " = ?2";
    sql += " WHERE name = ?3";
    StatusOr<internal::Statement> stmt = db.Prepare(sql);
    ASSERT_TRUE(stmt.ok()) << stmt.status().ToString();
    ASSERT_TRUE(stmt->BindBlob(1, blob).ok());
    if (fix_crc) {
      ASSERT_TRUE(stmt->BindInt64(2, internal::Crc32(blob)).ok());
    }
    ASSERT_TRUE(stmt->BindText(3, name).ok());
    ASSERT_TRUE(stmt->Run().ok());
    ASSERT_EQ(db.Changes(), 1);
  }

  std::string GetBlob(const std::string& table, const std::string& col, const std::string& name) {
    internal::Database db = Raw();
    StatusOr<internal::Statement> stmt =
        db.Prepare("SELECT " + col + " FROM " + table + " WHERE name = ?1");
    EXPECT_TRUE(stmt.ok());
    EXPECT_TRUE(stmt->BindText(1, name).ok());
    StatusOr<bool> row = stmt->Step();
    EXPECT_TRUE(row.ok() && *row);
    return stmt->ColumnBlob(0);
  }

  // Runs `child` in a forked process, which must end with _exit; returns its exit code.
  template <typename F>
  int InChild(F child) {
    const pid_t pid = ::fork();
    if (pid == 0) {
      child();
      ::_exit(100);  // the child was supposed to die inside
    }
    int wstatus = 0;
    EXPECT_EQ(::waitpid(pid, &wstatus, 0), pid);
    EXPECT_TRUE(WIFEXITED(wstatus));
    return WEXITSTATUS(wstatus);
  }

  TempDir dir_;
  const std::string db_path_ = dir_.File("models.db");
};

// ---------------------------------------------------------------------------- open, versions

TEST_F(ModelStoreTest, CreatesAWalDatabaseWithTheCurrentSchemaVersion) {
  { ASSERT_NE(OpenStore(), nullptr); }
  EXPECT_EQ(RawInt("PRAGMA user_version"), ModelStore::kSchemaVersion);
  EXPECT_EQ(RawInt("PRAGMA application_id"), ModelStore::kApplicationId);
  internal::Database db = Raw();
  EXPECT_EQ(*db.QueryText("PRAGMA journal_mode"), "wal");
  EXPECT_EQ(*db.QueryInt64("SELECT count(*) FROM sqlite_schema WHERE type = 'table' AND name IN "
                           "('color_tables', 'spots', 'targets')"),
            3);
}

TEST_F(ModelStoreTest, MissingFileWithoutCreateIsNotFound) {
  ModelStore::Options options;
  options.create_if_missing = false;
  StatusOr<std::unique_ptr<ModelStore>> store = ModelStore::Open(db_path_, options);
  EXPECT_EQ(store.status().code, StatusCode::kNotFound);
  EXPECT_FALSE(std::filesystem::exists(db_path_));
}

TEST_F(ModelStoreTest, RefusesANewerSchemaVersionNamingBothVersions) {
  { ASSERT_NE(OpenStore(), nullptr); }
  ASSERT_TRUE(Raw().Exec("PRAGMA user_version = 7").ok());
  StatusOr<std::unique_ptr<ModelStore>> store = ModelStore::Open(db_path_);
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code, StatusCode::kFailedPrecondition);
  EXPECT_THAT(store.status().message, HasSubstr("schema version 7"));
  EXPECT_THAT(store.status().message, HasSubstr("newer panoloc"));
  EXPECT_THAT(store.status().message, HasSubstr("up to 1"));
  EXPECT_EQ(RawInt("PRAGMA user_version"), 7);  // left as it was
}

TEST_F(ModelStoreTest, MigratesAnEmptyVersionZeroDatabase) {
  // An SQLite file with nothing in it (a table made and dropped, so that the header is there).
  ASSERT_TRUE(Raw().Exec("CREATE TABLE t (x INTEGER); DROP TABLE t").ok());
  ASSERT_NE(OpenStore(), nullptr);
  EXPECT_EQ(RawInt("PRAGMA user_version"), ModelStore::kSchemaVersion);
}

TEST_F(ModelStoreTest, RefusesAZeroByteFileInsteadOfInitialisingIt) {
  { internal::Database db = Raw(); }  // SQLite leaves a 0-byte file
  ASSERT_EQ(std::filesystem::file_size(db_path_), 0u);
  StatusOr<std::unique_ptr<ModelStore>> store = ModelStore::Open(db_path_);
  EXPECT_EQ(store.status().code, StatusCode::kDataLoss);
  EXPECT_THAT(store.status().message, HasSubstr("is empty (0 bytes)"));
  EXPECT_EQ(std::filesystem::file_size(db_path_), 0u);  // left as it was
}

TEST_F(ModelStoreTest, RefusesAnotherApplicationsDatabase) {
  ASSERT_TRUE(Raw().Exec("CREATE TABLE photos (id INTEGER)").ok());
  StatusOr<std::unique_ptr<ModelStore>> store = ModelStore::Open(db_path_);
  EXPECT_EQ(store.status().code, StatusCode::kFailedPrecondition);
  EXPECT_THAT(store.status().message, HasSubstr("not a panoloc database"));

  ASSERT_TRUE(Raw().Exec("PRAGMA application_id = 42").ok());
  store = ModelStore::Open(db_path_);
  EXPECT_EQ(store.status().code, StatusCode::kFailedPrecondition);
  EXPECT_THAT(store.status().message, HasSubstr("another application"));
}

TEST_F(ModelStoreTest, RefusesAFileThatIsNotSqliteWithoutTouchingIt) {
  std::string garbage(8192, 'g');
  WriteAll(db_path_, garbage);
  StatusOr<std::unique_ptr<ModelStore>> store = ModelStore::Open(db_path_);
  ASSERT_FALSE(store.ok());
  EXPECT_EQ(store.status().code, StatusCode::kDataLoss);
  EXPECT_THAT(store.status().message, HasSubstr("not a panoloc database"));
  EXPECT_EQ(ReadAll(db_path_), garbage);
}

// ---------------------------------------------------------------------------- round trips

TEST_F(ModelStoreTest, ColorTableRoundTripsAndIsReplaced) {
  auto store = OpenStore();
  StatusOr<Calibration> none = store->LoadColorTable();
  EXPECT_EQ(none.status().code, StatusCode::kNotFound);
  EXPECT_THAT(none.status().message, HasSubstr("not calibrated"));

  const Calibration first = RandomCalibration(1, /*bits=*/6);
  ASSERT_TRUE(store->SaveColorTable(first).ok());
  StatusOr<Calibration> back = store->LoadColorTable();
  ASSERT_TRUE(back.ok()) << back.status().ToString();
  ExpectCalibrationsEqual(first, *back);

  const Calibration second = RandomCalibration(2, /*bits=*/5);
  ASSERT_TRUE(store->SaveColorTable(second).ok());
  back = store->LoadColorTable();
  ASSERT_TRUE(back.ok());
  ExpectCalibrationsEqual(second, *back);
  EXPECT_EQ(RawInt("SELECT count(*) FROM color_tables"), 1);

  EXPECT_EQ(store->SaveColorTable(Calibration{}).code, StatusCode::kInvalidArgument);
}

TEST_F(ModelStoreTest, SpotsRoundTripAndListInNameOrder) {
  auto store = OpenStore();
  const Spot c = RandomSpot("charlie", 3), a = RandomSpot("alpha", 1), b = RandomSpot("bravo", 2);
  for (const Spot* s : {&c, &a, &b}) ASSERT_TRUE(store->PutSpot(*s).ok());
  StatusOr<Spot> got = store->GetSpot("bravo");
  ASSERT_TRUE(got.ok()) << got.status().ToString();
  ExpectSpotsEqual(b, *got);
  StatusOr<SpotListing> list = store->ListSpots();
  ASSERT_TRUE(list.ok());
  EXPECT_THAT(Names(*list), ElementsAre("alpha", "bravo", "charlie"));
  EXPECT_TRUE(list->corrupt.empty());
  ExpectSpotsEqual(a, list->spots[0]);
  ExpectSpotsEqual(c, list->spots[2]);
}

TEST_F(ModelStoreTest, PutSpotReplacesOrRefusesByMode) {
  auto store = OpenStore();
  ASSERT_TRUE(store->PutSpot(RandomSpot("hall", 1)).ok());
  const Spot relearned = RandomSpot("hall", 2);
  ASSERT_TRUE(store->PutSpot(relearned).ok());
  ExpectSpotsEqual(relearned, *store->GetSpot("hall"));

  const Status s = store->PutSpot(RandomSpot("hall", 3), ModelStore::WriteMode::kInsertOnly);
  EXPECT_EQ(s.code, StatusCode::kAlreadyExists);
  EXPECT_THAT(s.message, HasSubstr("'hall' already exists"));
  ExpectSpotsEqual(relearned, *store->GetSpot("hall"));
}

TEST_F(ModelStoreTest, InvalidSpotsAndUnknownNamesAreRefused) {
  auto store = OpenStore();
  Spot bad = RandomSpot("hall", 1);
  bad.learned.self_confidence = 1.5;
  Status s = store->PutSpot(bad);
  EXPECT_EQ(s.code, StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message, HasSubstr("self_confidence"));
  bad = RandomSpot("bad\tname", 1);
  EXPECT_EQ(store->PutSpot(bad).code, StatusCode::kInvalidArgument);
  StatusOr<Spot> missing = store->GetSpot("hall");
  EXPECT_EQ(missing.status().code, StatusCode::kNotFound);
  EXPECT_THAT(missing.status().message, HasSubstr("no spot named 'hall'"));
  EXPECT_TRUE(store->ListSpots()->spots.empty());
}

TEST_F(ModelStoreTest, TargetsRoundTrip) {
  auto store = OpenStore();
  const Target sofa = RandomTarget("sofa", {"a", "b", "c"}, 1);
  const Target door = RandomTarget("door", {"a"}, 2, /*with_pose=*/false);
  ASSERT_TRUE(store->PutTarget(sofa).ok());
  ASSERT_TRUE(store->PutTarget(door).ok());
  EXPECT_EQ(*store->GetTarget("sofa"), sofa);
  EXPECT_EQ(*store->GetTarget("door"), door);
  StatusOr<TargetListing> list = store->ListTargets();
  ASSERT_TRUE(list.ok());
  EXPECT_THAT(Names(*list), ElementsAre("door", "sofa"));
  EXPECT_EQ(store->GetTarget("bed").status().code, StatusCode::kNotFound);
  EXPECT_EQ(
      store->PutTarget(RandomTarget("sofa", {"x"}, 3), ModelStore::WriteMode::kInsertOnly).code,
      StatusCode::kAlreadyExists);
  const Target replaced = RandomTarget("sofa", {"x"}, 4);
  ASSERT_TRUE(store->PutTarget(replaced).ok());
  EXPECT_EQ(*store->GetTarget("sofa"), replaced);
}

TEST_F(ModelStoreTest, EverythingIsStillThereAfterReopening) {
  const Calibration cal = RandomCalibration(5);
  const std::vector<Spot> spots = {RandomSpot("a", 1), RandomSpot("b", 2), RandomSpot("c", 3)};
  const Target t = RandomTarget("t", {"a", "b", "c"}, 4);
  {
    auto store = OpenStore();
    ASSERT_TRUE(store->SaveColorTable(cal).ok());
    for (const Spot& s : spots) ASSERT_TRUE(store->PutSpot(s).ok());
    ASSERT_TRUE(store->PutTarget(t).ok());
  }
  auto store = OpenStore();
  ExpectCalibrationsEqual(cal, *store->LoadColorTable());
  StatusOr<SpotListing> list = store->ListSpots();
  ASSERT_TRUE(list.ok());
  ASSERT_EQ(list->spots.size(), 3u);
  for (size_t i = 0; i < spots.size(); ++i) ExpectSpotsEqual(spots[i], list->spots[i]);
  EXPECT_EQ(*store->GetTarget("t"), t);
}

// ---------------------------------------------------------------------------- corruption

TEST_F(ModelStoreTest, CorruptSpotBlobIsDataLossAndTheOthersAreStillListed) {
  auto store = OpenStore();
  for (const char* n : {"a", "b", "c"}) ASSERT_TRUE(store->PutSpot(RandomSpot(n, n[0])).ok());
  std::string blob = GetBlob("spots", "model", "b");
  blob[blob.size() / 2] ^= 0x10;
  SetBlob("spots", "model", "model_crc32", "b", blob, /*fix_crc=*/false);

  StatusOr<SpotListing> list = store->ListSpots();
  ASSERT_TRUE(list.ok()) << list.status().ToString();
  EXPECT_THAT(Names(*list), ElementsAre("a", "c"));
  ASSERT_EQ(list->corrupt.size(), 1u);
  EXPECT_EQ(list->corrupt[0].name, "b");
  EXPECT_EQ(list->corrupt[0].status.code, StatusCode::kDataLoss);
  EXPECT_THAT(list->corrupt[0].status.message, HasSubstr("spot 'b' is corrupt"));
  EXPECT_THAT(list->corrupt[0].status.message, HasSubstr("checksum mismatch"));

  StatusOr<Spot> got = store->GetSpot("b");
  EXPECT_EQ(got.status().code, StatusCode::kDataLoss);
  EXPECT_THAT(got.status().message, HasSubstr("'b'"));
  EXPECT_TRUE(store->GetSpot("a").ok());
  EXPECT_EQ(store->ExportSpot("b", dir_.File("b.spot")).code, StatusCode::kDataLoss);
  EXPECT_FALSE(std::filesystem::exists(dir_.File("b.spot")));

  // A corrupt spot can still be renamed and forgotten.
  ASSERT_TRUE(store->RenameSpot("b", "b2").ok());
  ASSERT_TRUE(store->ForgetSpot("b2").ok());
  list = store->ListSpots();
  EXPECT_TRUE(list->corrupt.empty());
  EXPECT_THAT(Names(*list), ElementsAre("a", "c"));
}

TEST_F(ModelStoreTest, UnparsableOrInvalidBlobWithAMatchingChecksumIsDataLoss) {
  auto store = OpenStore();
  for (const char* n : {"a", "b", "c"}) ASSERT_TRUE(store->PutSpot(RandomSpot(n, n[0])).ok());
  SetBlob("spots", "model", "model_crc32", "a", std::string(300, '\xFF'), /*fix_crc=*/true);
  proto::StoredPanoramaModel short_counts = ToProto(RandomSpot("c", 9).model);
  short_counts.mutable_counts()->resize(1000);
  SetBlob("spots", "model", "model_crc32", "c", short_counts.SerializeAsString(),
          /*fix_crc=*/true);

  StatusOr<SpotListing> list = store->ListSpots();
  ASSERT_TRUE(list.ok());
  EXPECT_THAT(Names(*list), ElementsAre("b"));
  ASSERT_EQ(list->corrupt.size(), 2u);
  EXPECT_EQ(list->corrupt[0].name, "a");
  EXPECT_EQ(list->corrupt[0].status.code, StatusCode::kDataLoss);
  EXPECT_THAT(list->corrupt[0].status.message, HasSubstr("does not parse"));
  EXPECT_EQ(list->corrupt[1].name, "c");
  EXPECT_EQ(list->corrupt[1].status.code, StatusCode::kDataLoss);
  EXPECT_THAT(list->corrupt[1].status.message, HasSubstr("spot 'c' is corrupt"));
  EXPECT_THAT(list->corrupt[1].status.message, HasSubstr("counts has 1000 bytes"));
}

TEST_F(ModelStoreTest, ARowFromANewerModelFormatIsReportedNotMisread) {
  auto store = OpenStore();
  ASSERT_TRUE(store->PutSpot(RandomSpot("a", 1)).ok());
  ASSERT_TRUE(store->PutSpot(RandomSpot("b", 2)).ok());
  ASSERT_TRUE(Raw().Exec("UPDATE spots SET model_format_version = 9 WHERE name = 'a'").ok());
  StatusOr<SpotListing> list = store->ListSpots();
  ASSERT_TRUE(list.ok());
  EXPECT_THAT(Names(*list), ElementsAre("b"));
  ASSERT_EQ(list->corrupt.size(), 1u);
  EXPECT_EQ(list->corrupt[0].status.code, StatusCode::kFailedPrecondition);
  EXPECT_THAT(list->corrupt[0].status.message, HasSubstr("spot 'a'"));
  EXPECT_THAT(list->corrupt[0].status.message, HasSubstr("format version 9"));
}

TEST_F(ModelStoreTest, CorruptTargetAndColorTableAreDataLoss) {
  auto store = OpenStore();
  ASSERT_TRUE(store->SaveColorTable(RandomCalibration(1)).ok());
  ASSERT_TRUE(store->PutTarget(RandomTarget("x", {"a"}, 1)).ok());
  ASSERT_TRUE(store->PutTarget(RandomTarget("y", {"a"}, 2)).ok());
  SetBlob("targets", "blob", "crc32", "x", "garbage", /*fix_crc=*/false);
  {
    internal::Database db = Raw();
    ASSERT_TRUE(db.Exec("UPDATE color_tables SET blob = substr(blob, 1, 100)").ok());
  }
  StatusOr<TargetListing> list = store->ListTargets();
  ASSERT_TRUE(list.ok());
  EXPECT_THAT(Names(*list), ElementsAre("y"));
  ASSERT_EQ(list->corrupt.size(), 1u);
  EXPECT_THAT(list->corrupt[0].status.message, HasSubstr("target 'x' is corrupt"));
  EXPECT_EQ(store->GetTarget("x").status().code, StatusCode::kDataLoss);
  StatusOr<Calibration> cal = store->LoadColorTable();
  EXPECT_EQ(cal.status().code, StatusCode::kDataLoss);
  EXPECT_THAT(cal.status().message, HasSubstr("colour table is corrupt"));
  // A new calibration replaces the corrupt one.
  ASSERT_TRUE(store->SaveColorTable(RandomCalibration(2)).ok());
  EXPECT_TRUE(store->LoadColorTable().ok());
}

// ---------------------------------------------------------------------------- rename, forget

TEST_F(ModelStoreTest, RenameSpotSemantics) {
  auto store = OpenStore();
  const Spot a = RandomSpot("a", 1);
  ASSERT_TRUE(store->PutSpot(a).ok());
  ASSERT_TRUE(store->PutSpot(RandomSpot("b", 2)).ok());

  ASSERT_TRUE(store->RenameSpot("a", "kitchen").ok());
  EXPECT_EQ(store->GetSpot("a").status().code, StatusCode::kNotFound);
  Spot expected = a;
  expected.name = "kitchen";
  ExpectSpotsEqual(expected, *store->GetSpot("kitchen"));

  Status s = store->RenameSpot("nope", "x");
  EXPECT_EQ(s.code, StatusCode::kNotFound);
  EXPECT_THAT(s.message, HasSubstr("no spot named 'nope'"));
  s = store->RenameSpot("kitchen", "b");
  EXPECT_EQ(s.code, StatusCode::kAlreadyExists);
  EXPECT_THAT(s.message, HasSubstr("'b' already exists"));
  ExpectSpotsEqual(expected, *store->GetSpot("kitchen"));  // untouched
  EXPECT_EQ(store->RenameSpot("kitchen", "").code, StatusCode::kInvalidArgument);
  EXPECT_TRUE(store->RenameSpot("kitchen", "kitchen").ok());
  EXPECT_THAT(Names(*store->ListSpots()), ElementsAre("b", "kitchen"));
}

TEST_F(ModelStoreTest, ForgetSpotSemantics) {
  auto store = OpenStore();
  ASSERT_TRUE(store->PutSpot(RandomSpot("a", 1)).ok());
  ASSERT_TRUE(store->PutSpot(RandomSpot("b", 2)).ok());
  ASSERT_TRUE(store->ForgetSpot("a").ok());
  EXPECT_EQ(store->GetSpot("a").status().code, StatusCode::kNotFound);
  const Status s = store->ForgetSpot("a");
  EXPECT_EQ(s.code, StatusCode::kNotFound);
  EXPECT_THAT(s.message, HasSubstr("no spot named 'a'"));
  EXPECT_THAT(Names(*store->ListSpots()), ElementsAre("b"));
}

TEST_F(ModelStoreTest, TargetsFollowRenamedAndForgottenSpots) {
  auto store = OpenStore();
  for (const char* n : {"a", "b", "c"}) ASSERT_TRUE(store->PutSpot(RandomSpot(n, n[0])).ok());
  const Target t = RandomTarget("t", {"a", "b", "c"}, 1);
  ASSERT_TRUE(store->PutTarget(t).ok());
  ASSERT_TRUE(store->PutTarget(RandomTarget("u", {"c"}, 2)).ok());

  ASSERT_TRUE(store->RenameSpot("a", "z").ok());
  Target got = *store->GetTarget("t");
  ASSERT_EQ(got.confidences.size(), 3u);
  EXPECT_EQ(got.confidences[0].spot_name, "b");
  EXPECT_EQ(got.confidences[1].spot_name, "c");
  EXPECT_EQ(got.confidences[2].spot_name, "z");
  EXPECT_EQ(got.confidences[2].confidence, t.confidences[0].confidence);

  ASSERT_TRUE(store->ForgetSpot("c").ok());
  got = *store->GetTarget("t");
  ASSERT_EQ(got.confidences.size(), 2u);
  EXPECT_EQ(got.confidences[0].spot_name, "b");
  EXPECT_EQ(got.confidences[1].spot_name, "z");
  EXPECT_TRUE(store->GetTarget("u")->confidences.empty());
  EXPECT_EQ(got.pose, t.pose);
}

TEST_F(ModelStoreTest, RenameAndForgetTargetSemantics) {
  auto store = OpenStore();
  const Target t = RandomTarget("t", {"a"}, 1);
  ASSERT_TRUE(store->PutTarget(t).ok());
  ASSERT_TRUE(store->PutTarget(RandomTarget("u", {"a"}, 2)).ok());
  ASSERT_TRUE(store->RenameTarget("t", "sofa").ok());
  Target expected = t;
  expected.name = "sofa";
  EXPECT_EQ(*store->GetTarget("sofa"), expected);
  EXPECT_EQ(store->GetTarget("t").status().code, StatusCode::kNotFound);
  EXPECT_EQ(store->RenameTarget("t", "x").code, StatusCode::kNotFound);
  const Status clash = store->RenameTarget("sofa", "u");
  EXPECT_EQ(clash.code, StatusCode::kAlreadyExists);
  EXPECT_THAT(clash.message, HasSubstr("a target named 'u' already exists"));
  ASSERT_TRUE(store->ForgetTarget("sofa").ok());
  EXPECT_EQ(store->ForgetTarget("sofa").code, StatusCode::kNotFound);
  EXPECT_THAT(Names(*store->ListTargets()), ElementsAre("u"));
}

// ---------------------------------------------------------------------------- export, import

TEST_F(ModelStoreTest, ExportImportRoundTripIntoAnotherDatabase) {
  auto store = OpenStore();
  const Spot hall = RandomSpot("hall", 1);
  ASSERT_TRUE(store->PutSpot(hall).ok());
  const std::string file = dir_.File("hall.spot");
  ASSERT_TRUE(store->ExportSpot("hall", file).ok());
  EXPECT_EQ(store->ExportSpot("nope", dir_.File("nope.spot")).code, StatusCode::kNotFound);

  StatusOr<std::unique_ptr<ModelStore>> other = ModelStore::Open(dir_.File("other.db"));
  ASSERT_TRUE(other.ok());
  StatusOr<std::string> name = (*other)->ImportSpot(file);
  ASSERT_TRUE(name.ok()) << name.status().ToString();
  EXPECT_EQ(*name, "hall");
  ExpectSpotsEqual(hall, *(*other)->GetSpot("hall"));

  // Same name again: refused, the stored spot untouched; under a new name: fine.
  StatusOr<std::string> again = (*other)->ImportSpot(file);
  EXPECT_EQ(again.status().code, StatusCode::kAlreadyExists);
  EXPECT_THAT(again.status().message, HasSubstr("'hall' already exists"));
  name = (*other)->ImportSpot(file, "hall 2");
  ASSERT_TRUE(name.ok());
  EXPECT_EQ(*name, "hall 2");
  Spot renamed = hall;
  renamed.name = "hall 2";
  ExpectSpotsEqual(renamed, *(*other)->GetSpot("hall 2"));
  EXPECT_EQ((*other)->ImportSpot(file, "").status().code, StatusCode::kInvalidArgument);

  // The byte variants give and take the same file image.
  StatusOr<std::string> bytes = store->ExportSpotBytes("hall");
  ASSERT_TRUE(bytes.ok());
  EXPECT_EQ(*bytes, ReadAll(file));
  name = (*other)->ImportSpotBytes(*bytes, "hall 3", "upload");
  ASSERT_TRUE(name.ok());
}

TEST_F(ModelStoreTest, BadImportFilesGiveClearErrorsAndStoreNothing) {
  auto store = OpenStore();
  ASSERT_TRUE(store->PutSpot(RandomSpot("hall", 1)).ok());
  const std::string good = *store->ExportSpotBytes("hall");
  ASSERT_TRUE(store->ForgetSpot("hall").ok());

  struct Case {
    std::string what;
    std::string bytes;
    StatusCode code;
    std::string message;
  };
  std::string newer = good;
  newer[8] = 2;
  std::string flipped = good;
  flipped[good.size() / 2] ^= 0x01;
  std::string magic = good;
  magic[0] = 'X';
  const std::vector<Case> cases = {
      {"truncated", good.substr(0, good.size() - 10), StatusCode::kDataLoss, "truncated"},
      {"truncated header", good.substr(0, 10), StatusCode::kDataLoss, "truncated"},
      {"empty", "", StatusCode::kDataLoss, "empty"},
      {"bad magic", magic, StatusCode::kInvalidArgument, "not a panoloc spot file"},
      {"newer version", newer, StatusCode::kFailedPrecondition, "version 2"},
      {"bad checksum", flipped, StatusCode::kDataLoss, "checksum mismatch"},
  };
  for (const Case& c : cases) {
    const std::string path = dir_.File(c.what + ".spot");
    WriteAll(path, c.bytes);
    StatusOr<std::string> r = store->ImportSpot(path);
    ASSERT_FALSE(r.ok()) << c.what;
    EXPECT_EQ(r.status().code, c.code) << c.what << ": " << r.status().ToString();
    EXPECT_THAT(r.status().message, HasSubstr(c.message)) << c.what;
    EXPECT_THAT(r.status().message, HasSubstr(path)) << c.what;
  }
  EXPECT_EQ(store->ImportSpot(dir_.File("missing.spot")).status().code, StatusCode::kNotFound);
  StatusOr<SpotListing> list = store->ListSpots();
  EXPECT_TRUE(list->spots.empty());
  EXPECT_TRUE(list->corrupt.empty());
}

TEST_F(ModelStoreTest, AFailedExportLeavesTheOldFileAndNoTemporaryFile) {
  ModelStore::Options options;
  bool fail = false;
  options.fault_hook_for_testing = [&fail](std::string_view point) {
    if (fail && point == "ExportSpot:before_rename") return InternalError("injected");
    return OkStatus();
  };
  auto store = OpenStore(options);
  ASSERT_TRUE(store->PutSpot(RandomSpot("hall", 1)).ok());
  const std::string file = dir_.File("hall.spot");
  ASSERT_TRUE(store->ExportSpot("hall", file).ok());
  const std::string old_bytes = ReadAll(file);

  ASSERT_TRUE(store->PutSpot(RandomSpot("hall", 2)).ok());
  fail = true;
  const Status s = store->ExportSpot("hall", file);
  EXPECT_EQ(s.code, StatusCode::kInternal);
  EXPECT_EQ(ReadAll(file), old_bytes);
  for (const auto& e : std::filesystem::directory_iterator(dir_.path())) {
    EXPECT_THAT(e.path().filename().string(), ::testing::Not(HasSubstr(".tmp.")));
  }
}

TEST_F(ModelStoreTest, AnExportKilledBeforeTheRenameLeavesTheOldFile) {
  {
    auto store = OpenStore();
    ASSERT_TRUE(store->PutSpot(RandomSpot("hall", 1)).ok());
    ASSERT_TRUE(store->ExportSpot("hall", dir_.File("hall.spot")).ok());
    ASSERT_TRUE(store->PutSpot(RandomSpot("hall", 2)).ok());
  }
  const std::string old_bytes = ReadAll(dir_.File("hall.spot"));
  const int code = InChild([&] {
    ModelStore::Options options;
    options.fault_hook_for_testing = [](std::string_view point) {
      if (point == "ExportSpot:before_rename") ::_exit(7);
      return OkStatus();
    };
    StatusOr<std::unique_ptr<ModelStore>> store = ModelStore::Open(db_path_, options);
    if (!store.ok()) ::_exit(1);
    (void)(*store)->ExportSpot("hall", dir_.File("hall.spot"));
  });
  ASSERT_EQ(code, 7);
  EXPECT_EQ(ReadAll(dir_.File("hall.spot")), old_bytes);
  StatusOr<Spot> imported = DecodeSpotFile(ReadAll(dir_.File("hall.spot")));
  EXPECT_TRUE(imported.ok());
}

// ---------------------------------------------------------------------------- atomicity

TEST_F(ModelStoreTest, AWriteThatFailsBeforeCommitIsNotVisible) {
  ModelStore::Options options;
  std::string fail_at;
  options.fault_hook_for_testing = [&fail_at](std::string_view point) {
    if (point == fail_at) return InternalError("injected failure at " + std::string(point));
    return OkStatus();
  };
  auto store = OpenStore(options);
  const Spot a = RandomSpot("a", 1);
  ASSERT_TRUE(store->PutSpot(a).ok());
  ASSERT_TRUE(store->PutSpot(RandomSpot("b", 2)).ok());
  const Target t = RandomTarget("t", {"a", "b"}, 3);
  ASSERT_TRUE(store->PutTarget(t).ok());
  const Calibration cal = RandomCalibration(4);
  ASSERT_TRUE(store->SaveColorTable(cal).ok());

  fail_at = "PutSpot";
  EXPECT_EQ(store->PutSpot(RandomSpot("new", 5)).code, StatusCode::kInternal);
  EXPECT_EQ(store->PutSpot(RandomSpot("a", 6)).code, StatusCode::kInternal);
  fail_at = "RenameSpot";
  EXPECT_EQ(store->RenameSpot("a", "z").code, StatusCode::kInternal);
  fail_at = "ForgetSpot";
  EXPECT_EQ(store->ForgetSpot("b").code, StatusCode::kInternal);
  fail_at = "PutTarget";
  EXPECT_EQ(store->PutTarget(RandomTarget("t", {"x"}, 7)).code, StatusCode::kInternal);
  fail_at = "RenameTarget";
  EXPECT_EQ(store->RenameTarget("t", "t2").code, StatusCode::kInternal);
  fail_at = "ForgetTarget";
  EXPECT_EQ(store->ForgetTarget("t").code, StatusCode::kInternal);
  fail_at = "SaveColorTable";
  EXPECT_EQ(store->SaveColorTable(RandomCalibration(8)).code, StatusCode::kInternal);
  fail_at = "ImportSpot";
  const std::string file = EncodeSpotFile(RandomSpot("imported", 9));
  EXPECT_EQ(store->ImportSpotBytes(file).status().code, StatusCode::kInternal);
  fail_at.clear();

  // Nothing of the failed writes is visible, on this connection or after reopening.
  for (int pass = 0; pass < 2; ++pass) {
    SCOPED_TRACE(pass == 0 ? "same connection" : "reopened");
    EXPECT_THAT(Names(*store->ListSpots()), ElementsAre("a", "b"));
    ExpectSpotsEqual(a, *store->GetSpot("a"));
    EXPECT_EQ(*store->GetTarget("t"), t);
    EXPECT_THAT(Names(*store->ListTargets()), ElementsAre("t"));
    ExpectCalibrationsEqual(cal, *store->LoadColorTable());
    store.reset();
    store = OpenStore();
  }
  // And the store still works.
  ASSERT_TRUE(store->PutSpot(RandomSpot("c", 10)).ok());
}

TEST_F(ModelStoreTest, AProcessKilledInTheMiddleOfATransactionLeavesNoTrace) {
  const Spot kept = RandomSpot("kept", 1);
  const Target t = RandomTarget("t", {"kept"}, 2);
  {
    auto store = OpenStore();
    ASSERT_TRUE(store->PutSpot(kept).ok());
    ASSERT_TRUE(store->PutTarget(t).ok());
  }
  // Each child dies after its write's statements ran and before COMMIT.
  const std::vector<std::string> points = {"PutSpot", "PutSpot", "RenameSpot", "ForgetSpot",
                                           "ImportSpot"};
  for (size_t i = 0; i < points.size(); ++i) {
    SCOPED_TRACE(points[i] + " #" + std::to_string(i));
    const int code = InChild([&] {
      ModelStore::Options options;
      const std::string point = points[i];
      options.fault_hook_for_testing = [point](std::string_view p) {
        if (p == point) ::_exit(9);
        return OkStatus();
      };
      StatusOr<std::unique_ptr<ModelStore>> store = ModelStore::Open(db_path_, options);
      if (!store.ok()) ::_exit(1);
      ModelStore& s = **store;
      switch (i) {
        case 0:
          (void)s.PutSpot(RandomSpot("lost", 3));
          break;
        case 1:
          (void)s.PutSpot(RandomSpot("kept", 4));
          break;
        case 2:
          (void)s.RenameSpot("kept", "renamed");
          break;
        case 3:
          (void)s.ForgetSpot("kept");
          break;
        case 4:
          (void)s.ImportSpotBytes(EncodeSpotFile(RandomSpot("lost", 5)));
          break;
      }
    });
    ASSERT_EQ(code, 9);
    auto store = OpenStore();
    StatusOr<SpotListing> list = store->ListSpots();
    ASSERT_TRUE(list.ok());
    EXPECT_THAT(Names(*list), ElementsAre("kept"));
    EXPECT_TRUE(list->corrupt.empty());
    ExpectSpotsEqual(kept, list->spots[0]);
    EXPECT_EQ(*store->GetTarget("t"), t);
  }
}

}  // namespace
}  // namespace panoloc::storage
