// Range checks at the daemon's boundaries: requests (daemon/request_checks.h), stored records
// and spot files (storage/), and the localizer's own preconditions (core/mcl.h). A value out of
// its physical range is refused naming the field; a stored one is skipped as DATA_LOSS naming
// the record, never crashes a start.

#include <gtest/gtest.h>
#include <sqlite3.h>

#include <cmath>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include "core/mcl.h"
#include "daemon/config.h"
#include "daemon/request_checks.h"
#include "storage/conversions.h"
#include "storage/model_store.h"
#include "storage/spot_file.h"
#include "storage/testing/test_records.h"

namespace panoloc {
namespace {

namespace fs = std::filesystem;

proto::Request LearnAt(double x, double y) {
  proto::Request r;
  r.set_id(7);
  auto* l = r.mutable_start_goal()->mutable_learn_spot();
  l->set_name("zz");
  l->mutable_position()->set_x_m(x);
  l->mutable_position()->set_y_m(y);
  return r;
}

proto::Request TeleportTo(double x, double y, double heading_deg) {
  proto::Request r;
  r.set_id(8);
  r.mutable_sim_teleport()->set_x_m(x);
  r.mutable_sim_teleport()->set_y_m(y);
  r.mutable_sim_teleport()->set_heading_deg(heading_deg);
  return r;
}

TEST(RequestChecksTest, LearnPositionOutOfRangeIsRefusedNamingTheField) {
  EXPECT_EQ(daemon::CheckRequest(LearnAt(1.0, -2.0)), "");
  EXPECT_EQ(daemon::CheckRequest(LearnAt(1000.0, -1000.0)), "");
  const std::string huge = daemon::CheckRequest(LearnAt(1e308, -1e308));
  EXPECT_NE(huge.find("start_goal.learn_spot.position.x_m"), std::string::npos) << huge;
  const std::string far = daemon::CheckRequest(LearnAt(0.0, 1e6));
  EXPECT_NE(far.find("start_goal.learn_spot.position.y_m"), std::string::npos) << far;
  const std::string nan = daemon::CheckRequest(LearnAt(std::nan(""), 0.0));
  EXPECT_NE(nan.find("not finite"), std::string::npos) << nan;
}

TEST(RequestChecksTest, TeleportOutOfRangeIsRefusedNamingTheField) {
  EXPECT_EQ(daemon::CheckRequest(TeleportTo(1.0, 1.0, 90.0)), "");
  EXPECT_NE(daemon::CheckRequest(TeleportTo(1e9, 1.0, 0.0)).find("sim_teleport.x_m"),
            std::string::npos);
  EXPECT_NE(daemon::CheckRequest(TeleportTo(1.0, 1.0, 1e300)).find("sim_teleport.heading_deg"),
            std::string::npos);
  EXPECT_NE(daemon::CheckRequest(TeleportTo(1.0, 1.0, INFINITY)).find("sim_teleport.heading_deg"),
            std::string::npos);
}

class RecordingService : public daemon::Service {
 public:
  void Handle(uint64_t, const proto::Request& request, daemon::ReplyFn reply) override {
    ++calls;
    reply(daemon::OkReply(request.id()));
  }
  int calls = 0;
};

TEST(RequestChecksTest, CheckedServiceKeepsBadRequestsFromTheEngine) {
  RecordingService inner;
  daemon::CheckedService checked(&inner);
  proto::Reply got;
  checked.Handle(1, LearnAt(1e308, -1e308), [&](proto::Reply r) { got = std::move(r); });
  EXPECT_EQ(inner.calls, 0);
  EXPECT_EQ(got.id(), 7u);
  EXPECT_EQ(got.status().code(), proto::Status::INVALID_ARGUMENT);
  EXPECT_NE(got.status().message().find("position.x_m"), std::string::npos);
  checked.Handle(1, LearnAt(0.5, 0.5), [&](proto::Reply r) { got = std::move(r); });
  EXPECT_EQ(inner.calls, 1);
  EXPECT_EQ(got.status().code(), proto::Status::OK);
}

TEST(MapBoundsTest, BoundsWhoseExtentOverflowsAreInvalid) {
  core::MapBounds b;
  b.min = Eigen::Vector2d(-1e308, -1e308);
  b.max = Eigen::Vector2d(1e308, 1e308);
  EXPECT_NE(b.Validate(), "");
  core::MonteCarloLocalizer mcl{core::MclOptions{}};
  EXPECT_THROW(mcl.Initialize(b), std::invalid_argument);
  b.min = Eigen::Vector2d(-10, -10);
  b.max = Eigen::Vector2d(10, 10);
  EXPECT_EQ(b.Validate(), "");
}

TEST(ConfigRangesTest, ValuesOutsideTheirUnitsRangeAreRefusedNamingTheKey) {
  daemon::DaemonSettings settings;
  std::string e = daemon::ApplyConfigText("learning { max_duration_s: inf }", "x.conf", &settings);
  EXPECT_NE(e.find("learning.max_duration_s"), std::string::npos) << e;
  e = daemon::ApplyConfigText("learning { max_duration_s: -5 }", "x.conf", &settings);
  EXPECT_NE(e.find("learning.max_duration_s must be > 0, got -5"), std::string::npos) << e;
  e = daemon::ApplyConfigText("go_to { timeout_s: 1e12 }", "x.conf", &settings);
  EXPECT_NE(e.find("go_to.timeout_s"), std::string::npos) << e;
  EXPECT_EQ(daemon::ApplyConfigText("go_to { timeout_s: 60 }", "x.conf", &settings), "");
}

TEST(ConfigRangesTest, ConfigPathThatIsNotARegularFileIsRefused) {
  daemon::DaemonSettings settings;
  std::string e = daemon::LoadConfigFile(fs::temp_directory_path().string(), &settings);
  EXPECT_NE(e.find("not a regular file"), std::string::npos) << e;
  e = daemon::LoadConfigFile("/dev/zero", &settings);
  EXPECT_NE(e.find("not a regular file"), std::string::npos) << e;
}

class StoredRangeTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = (fs::temp_directory_path() / ("panoloc-range-" + std::to_string(::getpid()))).string();
    fs::create_directories(dir_);
    path_ = dir_ + "/models.db";
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string dir_, path_;
};

TEST_F(StoredRangeTest, PutSpotFarAwayIsRefusedNamingTheField) {
  auto store = storage::ModelStore::Open(path_);
  ASSERT_TRUE(store.ok());
  storage::Spot spot = storage::testing::RandomSpot("zz", 3);
  spot.learned.position = Eigen::Vector2d(1e6, 0.0);
  const storage::Status s = (*store)->PutSpot(spot);
  EXPECT_EQ(s.code, storage::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message.find("Spot.x_m"), std::string::npos) << s.message;
  spot.learned.position = Eigen::Vector2d(1.0, 1.0);
  spot.heading_reference_rad = 1e300;
  EXPECT_NE((*store)->PutSpot(spot).message.find("heading_reference_rad"), std::string::npos);
  auto listing = (*store)->ListSpots();
  ASSERT_TRUE(listing.ok());
  EXPECT_TRUE(listing->spots.empty());
}

TEST_F(StoredRangeTest, StoredSpotOutOfRangeIsSkippedAsDataLossNamingIt) {
  {
    auto store = storage::ModelStore::Open(path_);
    ASSERT_TRUE(store.ok());
    ASSERT_TRUE((*store)->PutSpot(storage::testing::RandomSpot("good", 1)).ok());
    ASSERT_TRUE((*store)->PutSpot(storage::testing::RandomSpot("zz", 2)).ok());
  }
  // A row as an older panoloc (which checked finiteness only) could store it.
  sqlite3* db = nullptr;
  ASSERT_EQ(sqlite3_open(path_.c_str(), &db), SQLITE_OK);
  ASSERT_EQ(sqlite3_exec(db, "UPDATE spots SET x_m = 1e308, y_m = -1e308 WHERE name = 'zz'",
                         nullptr, nullptr, nullptr),
            SQLITE_OK);
  sqlite3_close(db);

  auto store = storage::ModelStore::Open(path_);
  ASSERT_TRUE(store.ok());
  auto listing = (*store)->ListSpots();
  ASSERT_TRUE(listing.ok());
  ASSERT_EQ(listing->spots.size(), 1u);
  EXPECT_EQ(listing->spots[0].name, "good");
  ASSERT_EQ(listing->corrupt.size(), 1u);
  EXPECT_EQ(listing->corrupt[0].name, "zz");
  EXPECT_EQ(listing->corrupt[0].status.code, storage::StatusCode::kDataLoss);
  EXPECT_NE(listing->corrupt[0].status.message.find("x_m"), std::string::npos);
  EXPECT_EQ((*store)->GetSpot("zz").status().code, storage::StatusCode::kDataLoss);
  // It can still be forgotten, which frees the name.
  EXPECT_TRUE((*store)->ForgetSpot("zz").ok());
}

TEST_F(StoredRangeTest, ChecksummedSpotFileOutOfRangeIsRefusedAtImport) {
  storage::Spot spot = storage::testing::RandomSpot("zz", 4);
  spot.learned.position = Eigen::Vector2d(1e308, -1e308);
  const std::string file = storage::EncodeSpotFile(spot);  // a valid checksum over bad content
  auto decoded = storage::DecodeSpotFile(file, "upload");
  EXPECT_EQ(decoded.status().code, storage::StatusCode::kInvalidArgument);
  EXPECT_NE(decoded.status().message.find("x_m"), std::string::npos) << decoded.status().message;
  auto store = storage::ModelStore::Open(path_);
  ASSERT_TRUE(store.ok());
  EXPECT_FALSE((*store)->ImportSpotBytes(file).ok());
  auto listing = (*store)->ListSpots();
  ASSERT_TRUE(listing.ok());
  EXPECT_TRUE(listing->spots.empty());
  EXPECT_TRUE(listing->corrupt.empty());
}

}  // namespace
}  // namespace panoloc
