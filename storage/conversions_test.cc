#include "storage/conversions.h"

#include <gmock/gmock.h>
#include <google/protobuf/stubs/logging.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <random>
#include <string>

#include "storage/testing/test_records.h"

namespace panoloc::storage {
namespace {

using testing::ExpectCalibrationsEqual;
using testing::ExpectSpotsEqual;
using ::testing::HasSubstr;
using testing::RandomCalibration;
using testing::RandomModel;
using testing::RandomSpot;
using testing::RandomTarget;

template <typename P>
P Reparse(const P& p) {
  std::string bytes;
  EXPECT_TRUE(p.SerializeToString(&bytes));
  P out;
  EXPECT_TRUE(out.ParseFromString(bytes));
  return out;
}

// ---------------------------------------------------------------------------- PanoramaModel

TEST(PanoramaModelConversionTest, RoundTripsThroughSerializedProto) {
  const core::PanoramaModel model = RandomModel(42);
  core::PanoramaModel back;
  ASSERT_TRUE(FromProto(Reparse(ToProto(model)), &back).ok());
  EXPECT_TRUE(back == model);
}

TEST(PanoramaModelConversionTest, EmptyModelRoundTrips) {
  const core::PanoramaModel model;
  core::PanoramaModel back = RandomModel(1);
  ASSERT_TRUE(FromProto(Reparse(ToProto(model)), &back).ok());
  EXPECT_TRUE(back == model);
}

TEST(PanoramaModelConversionTest, WritesVersionDimensionsAndLittleEndianCounts) {
  std::vector<uint16_t> counts(core::PanoramaModel::kNumCounts, 0);
  counts[0] = 0x1234;
  counts[counts.size() - 1] = 0xABCD;
  std::array<uint16_t, core::kNumSectors> seen{};
  seen[3] = 7;
  const proto::StoredPanoramaModel p =
      ToProto(core::PanoramaModel::FromCounts(std::move(counts), seen));
  EXPECT_EQ(p.format_version(), kPanoramaModelFormatVersion);
  EXPECT_EQ(p.num_sectors(), 80u);
  EXPECT_EQ(p.num_classes(), 10u);
  EXPECT_EQ(p.num_bins(), 5u);
  ASSERT_EQ(p.counts().size(), 80000u);
  EXPECT_EQ(static_cast<unsigned char>(p.counts()[0]), 0x34);
  EXPECT_EQ(static_cast<unsigned char>(p.counts()[1]), 0x12);
  EXPECT_EQ(static_cast<unsigned char>(p.counts()[79998]), 0xCD);
  EXPECT_EQ(static_cast<unsigned char>(p.counts()[79999]), 0xAB);
  ASSERT_EQ(p.seen_size(), 80);
  EXPECT_EQ(p.seen(3), 7u);
}

TEST(PanoramaModelConversionTest, RejectsMissingVersion) {
  proto::StoredPanoramaModel p = ToProto(RandomModel(2));
  p.set_format_version(0);
  core::PanoramaModel out;
  const Status s = FromProto(p, &out);
  EXPECT_EQ(s.code, StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message, HasSubstr("format_version"));
}

TEST(PanoramaModelConversionTest, RefusesNewerVersionNamingBoth) {
  proto::StoredPanoramaModel p = ToProto(RandomModel(2));
  p.set_format_version(kPanoramaModelFormatVersion + 1);
  core::PanoramaModel out;
  const Status s = FromProto(p, &out);
  EXPECT_EQ(s.code, StatusCode::kFailedPrecondition);
  EXPECT_THAT(s.message, HasSubstr("version 2"));
  EXPECT_THAT(s.message, HasSubstr("up to 1"));
}

TEST(PanoramaModelConversionTest, RejectsOtherDimensions) {
  core::PanoramaModel out;
  proto::StoredPanoramaModel p = ToProto(RandomModel(3));
  p.set_num_sectors(72);
  EXPECT_THAT(FromProto(p, &out).message, HasSubstr("num_sectors is 72"));
  p = ToProto(RandomModel(3));
  p.set_num_classes(8);
  EXPECT_THAT(FromProto(p, &out).message, HasSubstr("num_classes is 8"));
  p = ToProto(RandomModel(3));
  p.set_num_bins(4);
  EXPECT_THAT(FromProto(p, &out).message, HasSubstr("num_bins is 4"));
}

TEST(PanoramaModelConversionTest, RejectsWrongCountsSize) {
  proto::StoredPanoramaModel p = ToProto(RandomModel(4));
  p.mutable_counts()->resize(79999);
  core::PanoramaModel out;
  const Status s = FromProto(p, &out);
  EXPECT_EQ(s.code, StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message, HasSubstr("counts has 79999 bytes; expected 80000"));
}

TEST(PanoramaModelConversionTest, RejectsWrongSeenSizeAndRange) {
  core::PanoramaModel out;
  proto::StoredPanoramaModel p = ToProto(RandomModel(5));
  p.add_seen(1);
  EXPECT_THAT(FromProto(p, &out).message, HasSubstr("seen has 81 entries"));
  p = ToProto(RandomModel(5));
  p.set_seen(10, 65536);
  const Status s = FromProto(p, &out);
  EXPECT_EQ(s.code, StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message, HasSubstr("seen[10] is 65536"));
}

// ---------------------------------------------------------------------------- Calibration

TEST(CalibrationConversionTest, RoundTripsTableMixtureCameraAndTime) {
  const Calibration c = RandomCalibration(7);
  ASSERT_TRUE(Validate(c).ok());
  Calibration back;
  ASSERT_TRUE(FromProto(Reparse(ToProto(c)), &back).ok());
  ExpectCalibrationsEqual(c, back);
}

TEST(CalibrationConversionTest, RoundTripsDefaultSixBitTableWithoutMixture) {
  Calibration c = RandomCalibration(8, /*bits=*/6);
  c.mixture = {};
  Calibration back;
  ASSERT_TRUE(FromProto(Reparse(ToProto(c)), &back).ok());
  ExpectCalibrationsEqual(c, back);
  EXPECT_EQ(back.table.table().size(), 262144u);
}

TEST(CalibrationConversionTest, RoundTripsTheIlluminationModeAndRefusesAnUnknownOne) {
  Calibration c = RandomCalibration(10);
  Calibration back;
  ASSERT_TRUE(FromProto(Reparse(ToProto(c)), &back).ok());
  EXPECT_EQ(back.illumination, core::IlluminationOptions::Mode::kOff);
  EXPECT_EQ(ToProto(c).illumination(), "");  // a table made as the paper does writes nothing new
  c.illumination = core::IlluminationOptions::Mode::kFrame;
  ASSERT_TRUE(FromProto(Reparse(ToProto(c)), &back).ok());
  EXPECT_EQ(back.illumination, core::IlluminationOptions::Mode::kFrame);
  proto::StoredColorTable p = ToProto(c);
  p.set_illumination("bright");
  const Status s = FromProto(p, &back);
  EXPECT_EQ(s.code, StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message, HasSubstr("illumination is 'bright'"));
}

TEST(CalibrationConversionTest, ValidateRejectsEmptyTable) {
  Calibration c;
  const Status s = Validate(c);
  EXPECT_EQ(s.code, StatusCode::kInvalidArgument);
  EXPECT_THAT(s.message, HasSubstr("table is empty"));
}

TEST(CalibrationConversionTest, ValidateRejectsBadMixtureAndCamera) {
  Calibration c = RandomCalibration(9);
  c.mixture.classes.pop_back();
  EXPECT_THAT(Validate(c).message, HasSubstr("mixture has 9 classes"));
  c = RandomCalibration(9);
  c.mixture.classes[2].mean[1] = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THAT(Validate(c).message, HasSubstr("classes[2].mean[1] is not finite"));
  c = RandomCalibration(9);
  c.mixture.classes[0].weight = 1.5;
  EXPECT_THAT(Validate(c).message, HasSubstr("classes[0].weight is 1.5"));
  c = RandomCalibration(9);
  c.camera.shutter = 3;
  EXPECT_THAT(Validate(c).message, HasSubstr("camera.shutter is 3"));
}

TEST(CalibrationConversionTest, FromProtoRejectsBadTables) {
  Calibration out;
  proto::StoredColorTable p = ToProto(RandomCalibration(10));
  p.set_bits_per_channel(9);
  EXPECT_THAT(FromProto(p, &out).message, HasSubstr("bits_per_channel is 9"));
  p = ToProto(RandomCalibration(10));
  p.mutable_table()->pop_back();
  EXPECT_THAT(FromProto(p, &out).message, HasSubstr("table has 4095 entries; expected 4096"));
  p = ToProto(RandomCalibration(10));
  (*p.mutable_table())[100] = 10;
  EXPECT_THAT(FromProto(p, &out).message, HasSubstr("table[100] is class 10"));
  p = ToProto(RandomCalibration(10));
  p.mutable_classes(3)->mutable_covariance()->RemoveLast();
  EXPECT_THAT(FromProto(p, &out).message, HasSubstr("classes[3].covariance has 8 values"));
  p = ToProto(RandomCalibration(10));
  p.mutable_camera()->set_gain(7);
  EXPECT_THAT(FromProto(p, &out).message, HasSubstr("gain is 7"));
  p = ToProto(RandomCalibration(10));
  p.set_format_version(5);
  const Status s = FromProto(p, &out);
  EXPECT_EQ(s.code, StatusCode::kFailedPrecondition);
  EXPECT_THAT(s.message, HasSubstr("StoredColorTable format version 5"));
}

// ---------------------------------------------------------------------------- Spot

TEST(SpotConversionTest, RoundTrips) {
  const Spot spot = RandomSpot("kitchen", 11);
  ASSERT_TRUE(Validate(spot).ok());
  Spot back;
  ASSERT_TRUE(FromProto(Reparse(ToProto(spot)), &back).ok());
  ExpectSpotsEqual(spot, back);
}

TEST(SpotConversionTest, RejectsBadFieldsNamingThem) {
  Spot spot = RandomSpot("a", 12);
  spot.learned.position.x() = std::numeric_limits<double>::infinity();
  EXPECT_THAT(Validate(spot).message, HasSubstr("x_m is not finite"));
  spot = RandomSpot("a", 12);
  spot.heading_reference_rad = std::nan("");
  EXPECT_THAT(Validate(spot).message, HasSubstr("heading_reference_rad is not finite"));
  spot = RandomSpot("a", 12);
  spot.learned.self_confidence = 0.0;
  EXPECT_THAT(Validate(spot).message, HasSubstr("self_confidence is 0; expected (0, 1]"));
  spot.learned.self_confidence = 1.0;
  EXPECT_TRUE(Validate(spot).ok());

  proto::StoredSpot p = ToProto(RandomSpot("a", 12));
  p.clear_model();
  Spot out;
  EXPECT_THAT(FromProto(p, &out).message, HasSubstr("model is missing"));
  p = ToProto(RandomSpot("a", 12));
  p.mutable_model()->mutable_counts()->clear();
  EXPECT_THAT(FromProto(p, &out).message,
              HasSubstr("StoredSpot.model: StoredPanoramaModel.counts"));
}

TEST(NameTest, AcceptsUtf8AndRejectsBadNames) {
  EXPECT_TRUE(ValidateName("kitchen", "spot name").ok());
  EXPECT_TRUE(ValidateName("K\xC3\xBC"
                           "che 2",
                           "spot name")
                  .ok());                                                   // Küche 2
  EXPECT_TRUE(ValidateName("\xE5\x8F\xB0\xE6\x89\x80", "spot name").ok());  // 台所
  EXPECT_TRUE(ValidateName(std::string(128, 'x'), "spot name").ok());

  EXPECT_THAT(ValidateName("", "spot name").message, HasSubstr("spot name is empty"));
  EXPECT_THAT(ValidateName(std::string(129, 'x'), "spot name").message,
              HasSubstr("129 bytes long"));
  EXPECT_THAT(ValidateName("a\nb", "spot name").message, HasSubstr("control character"));
  EXPECT_THAT(ValidateName(std::string("a\0b", 3), "spot name").message,
              HasSubstr("control character"));
  EXPECT_THAT(ValidateName("\xC3(", "spot name").message, HasSubstr("not valid UTF-8"));
  EXPECT_THAT(ValidateName("\xC0\xAF", "spot name").message, HasSubstr("not valid UTF-8"));
  EXPECT_THAT(ValidateName("\xED\xA0\x80", "spot name").message, HasSubstr("not valid UTF-8"));
  EXPECT_THAT(ValidateName(" lead", "spot name").message, HasSubstr("starts or ends"));
  EXPECT_THAT(ValidateName("trail ", "spot name").message, HasSubstr("starts or ends"));
}

// ---------------------------------------------------------------------------- Target

TEST(TargetConversionTest, RoundTripsWithAndWithoutPoseAndSortsConfidences) {
  for (bool with_pose : {true, false}) {
    Target t = RandomTarget("sofa", {"zeta", "alpha", "mid"}, 13, with_pose);
    std::reverse(t.views.begin(), t.views.end());  // sorted on the way back
    ASSERT_TRUE(Validate(t).ok());
    Target back;
    ASSERT_TRUE(FromProto(Reparse(ToProto(t)), &back).ok());
    std::sort(
        t.confidences.begin(), t.confidences.end(),
        [](const SpotConfidence& a, const SpotConfidence& b) { return a.spot_name < b.spot_name; });
    std::sort(t.views.begin(), t.views.end(),
              [](const TargetView& a, const TargetView& b) { return a.bin < b.bin; });
    EXPECT_EQ(back, t);
    EXPECT_EQ(back.confidences.front().spot_name, "alpha");
    EXPECT_EQ(back.pose.has_value(), with_pose);
    EXPECT_EQ(back.views.size(), with_pose ? 8u : 0u);
    if (with_pose) {
      EXPECT_EQ(back.views.front().bin, 2);
    }
  }
}

TEST(TargetConversionTest, RejectsDuplicateAndBadConfidences) {
  Target t = RandomTarget("sofa", {"a", "b", "a"}, 14);
  EXPECT_THAT(Validate(t).message, HasSubstr("lists spot 'a' twice"));
  t = RandomTarget("sofa", {"a", "b"}, 14);
  t.confidences[1].confidence = -0.1;
  EXPECT_THAT(Validate(t).message, HasSubstr("confidences[b] is -0.1"));
  t = RandomTarget("sofa", {"a"}, 14);
  t.pose->heading_rad = std::numeric_limits<double>::infinity();
  EXPECT_THAT(Validate(t).message, HasSubstr("pose.heading_rad is not finite"));
  t = RandomTarget("", {"a"}, 14);
  EXPECT_THAT(Validate(t).message, HasSubstr("name is empty"));
}

TEST(TargetConversionTest, RejectsBadViews) {
  const Target good = RandomTarget("sofa", {"a"}, 16);
  ASSERT_FALSE(good.views.empty());
  Target t = good;
  t.views.push_back(t.views.front());
  EXPECT_THAT(Validate(t).message,
              HasSubstr("lists bin " + std::to_string(t.views[0].bin) + " twice"));
  t = good;
  t.views[0].bin = kTargetViewBins;
  EXPECT_THAT(Validate(t).message, HasSubstr(".bin is 24; expected 0..23"));
  t = good;
  t.views[0].count = 0;
  EXPECT_THAT(Validate(t).message, HasSubstr(".count is 0; expected > 0"));
  t = good;
  t.views[0].y_m = std::numeric_limits<double>::quiet_NaN();
  EXPECT_THAT(Validate(t).message, HasSubstr(".y_m is not finite"));
  // From the stored form: a bin out of range, a count beyond int.
  proto::StoredTarget p = ToProto(good);
  p.mutable_views(1)->set_bin(4000000000u);
  Target back;
  EXPECT_THAT(FromProto(p, &back).message, HasSubstr("views[1].bin is 4000000000"));
  p = ToProto(good);
  p.mutable_views(0)->set_count(3000000000u);
  EXPECT_THAT(FromProto(p, &back).message, HasSubstr("views[0].count is 3000000000"));
  p = ToProto(good);
  p.mutable_views(0)->set_count(0);
  EXPECT_THAT(FromProto(p, &back).message, HasSubstr("views[0].count is 0"));
}

// ---------------------------------------------------------------------------- robustness

// Whatever bytes a file or a row holds, parsing and FromProto answer; they never crash.
TEST(ConversionRobustnessTest, RandomAndMutatedBytesNeverCrash) {
  google::protobuf::LogSilencer quiet;  // invalid UTF-8 in a string field is logged
  std::mt19937 rng(2024);
  std::string valid_spot;
  ToProto(RandomSpot("s", 15)).SerializeToString(&valid_spot);
  std::string valid_table;
  ToProto(RandomCalibration(15)).SerializeToString(&valid_table);
  std::string valid_target;
  ToProto(RandomTarget("t", {"a", "b"}, 15)).SerializeToString(&valid_target);
  std::uniform_int_distribution<int> byte(0, 255);
  int accepted = 0;
  for (int iter = 0; iter < 600; ++iter) {
    for (const std::string* base : {&valid_spot, &valid_table, &valid_target}) {
      std::string bytes = *base;
      const int flips = 1 + iter % 8;
      for (int f = 0; f < flips; ++f) {
        bytes[std::uniform_int_distribution<size_t>(0, bytes.size() - 1)(rng)] =
            static_cast<char>(byte(rng));
      }
      if (iter % 5 == 0) bytes.resize(std::uniform_int_distribution<size_t>(0, bytes.size())(rng));
      proto::StoredSpot ps;
      Spot spot;
      if (ps.ParseFromString(bytes) && FromProto(ps, &spot).ok()) ++accepted;
      proto::StoredColorTable pc;
      Calibration cal;
      if (pc.ParseFromString(bytes) && FromProto(pc, &cal).ok()) ++accepted;
      proto::StoredTarget pt;
      Target target;
      if (pt.ParseFromString(bytes) && FromProto(pt, &target).ok()) ++accepted;
    }
  }
  // Flipped count bytes still make a valid model; mostly we care that nothing crashed.
  EXPECT_GT(accepted, 0);
}

}  // namespace
}  // namespace panoloc::storage
