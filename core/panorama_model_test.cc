#include "core/panorama_model.h"

#include <gtest/gtest.h>

namespace panoloc::core {
namespace {

SectorObservation Obs(int sector, int bin_for_all) {
  SectorObservation o;
  o.sector = sector;
  o.bins.fill(static_cast<uint8_t>(bin_for_all));
  return o;
}

TEST(PanoramaModelTest, IsEightyKilobytes) {
  PanoramaModel m;
  EXPECT_EQ(m.counts().size() * sizeof(uint16_t), 80u * 100 * 5 * 2);
}

TEST(PanoramaModelTest, LearnedDistributionIsEquationTwo) {
  PanoramaModel m;
  m.AddSector(Obs(7, 2));
  m.AddSector(Obs(7, 2));
  m.AddSector(Obs(7, 4));
  EXPECT_EQ(m.times_seen(7), 3);
  EXPECT_EQ(m.times_seen(8), 0);
  EXPECT_EQ(m.count(7, 55, 2), 2);
  EXPECT_DOUBLE_EQ(m.PLearned(7, 55, 2), 2.0 / 3.0);
  EXPECT_DOUBLE_EQ(m.PLearned(7, 55, 4), 1.0 / 3.0);
  EXPECT_DOUBLE_EQ(m.PLearned(7, 55, 0), 0.0);
  EXPECT_DOUBLE_EQ(m.PLearned(8, 55, 0), 0.0);  // unseen sector
}

TEST(PanoramaModelTest, CountsSaturateAtSixteenBits) {
  PanoramaModel m;
  for (int i = 0; i < 70000; ++i) m.AddSector(Obs(0, 1));
  EXPECT_EQ(m.count(0, 0, 1), 65535);
  EXPECT_EQ(m.times_seen(0), 65535);
  EXPECT_DOUBLE_EQ(m.PLearned(0, 0, 1), 1.0);
}

TEST(PanoramaModelTest, RejectsBadObservationsAndCounts) {
  PanoramaModel m;
  EXPECT_THROW(m.AddSector(Obs(80, 1)), std::invalid_argument);
  EXPECT_THROW(m.AddSector(Obs(0, 5)), std::invalid_argument);
  EXPECT_THROW(PanoramaModel::FromCounts(std::vector<uint16_t>(10), {}), std::invalid_argument);
}

TEST(PanoramaModelTest, FromCountsRoundTrips) {
  PanoramaModel m;
  m.AddSector(Obs(3, 1));
  m.AddSector(Obs(79, 4));
  const PanoramaModel copy = PanoramaModel::FromCounts(m.counts(), m.seen());
  EXPECT_EQ(copy, m);
}

}  // namespace
}  // namespace panoloc::core
