// A spot's panorama model as a picture: the layout (a column per sector, a row per colour
// pair, the seen strip), the scale of the expected frequency bin, unseen sectors hatched, the
// PNG round trip, and the answers of the web gateway's /api/spot.png.

#include "daemon/spot_picture.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <png.h>

#include <set>

#include "storage/spot_file.h"

namespace panoloc::daemon {
namespace {

using ::testing::HasSubstr;

// Sector 0: pair 12 always in bin 4, every other pair in bin 0; sector 1: pair 12 half in bin 0
// and half in bin 4; sector 2 never seen; the others like sector 0, seen half as often.
core::PanoramaModel TestModel() {
  std::vector<uint16_t> counts(core::PanoramaModel::kNumCounts, 0);
  std::array<uint16_t, core::kNumSectors> seen{};
  auto at = [](int s, int p, int b) {
    return (static_cast<size_t>(s) * core::kNumPairs + p) * core::kNumBins + b;
  };
  for (int s = 0; s < core::kNumSectors; ++s) {
    if (s == 2) continue;
    const uint16_t n = s <= 1 ? 10 : 5;
    seen[s] = n;
    for (int p = 0; p < core::kNumPairs; ++p) counts[at(s, p, 0)] = n;
    counts[at(s, 12, 0)] = 0;
    counts[at(s, 12, 4)] = n;
  }
  counts[at(1, 12, 0)] = 5;
  counts[at(1, 12, 4)] = 5;
  return core::PanoramaModel::FromCounts(counts, seen);
}

std::array<uint8_t, 3> Pixel(const RgbImage& image, int x, int y) {
  const uint8_t* p = &image.rgb[(static_cast<size_t>(y) * image.width + x) * 3];
  return {p[0], p[1], p[2]};
}

constexpr std::array<uint8_t, 3> kDark = {68, 1, 84};       // bin 0
constexpr std::array<uint8_t, 3> kBright = {253, 231, 37};  // bin 4
constexpr std::array<uint8_t, 3> kMiddle = {33, 145, 140};  // bin 2

TEST(SpotPicture, HasAColumnPerSectorAndARowPerColourPair) {
  const RgbImage image = RenderSpotModel(TestModel());
  EXPECT_EQ(image.width, core::kNumSectors * kSpotPictureSectorWidth);
  EXPECT_EQ(image.height, core::kNumPairs * kSpotPicturePairHeight + kSpotPictureSeenHeight);
  ASSERT_EQ(image.rgb.size(), static_cast<size_t>(image.width) * image.height * 3);
  const int row12 = 12 * kSpotPicturePairHeight;
  EXPECT_EQ(Pixel(image, 0, row12), kBright);
  EXPECT_EQ(Pixel(image, kSpotPictureSectorWidth - 1, row12 + 1), kBright);
  EXPECT_EQ(Pixel(image, 0, row12 - 1), kDark);  // pair 11
  EXPECT_EQ(Pixel(image, 0, row12 + 2), kDark);  // pair 13
  // Half in bin 0 and half in bin 4: the middle of the scale.
  EXPECT_EQ(Pixel(image, kSpotPictureSectorWidth, row12), kMiddle);
}

TEST(SpotPicture, HatchesAnUnseenSectorAndShowsHowOftenEachWasSeen) {
  const RgbImage image = RenderSpotModel(TestModel());
  const int x = 2 * kSpotPictureSectorWidth;
  std::set<std::array<uint8_t, 3>> colours;
  for (int y = 0; y < image.height; ++y) {
    for (int dx = 0; dx < kSpotPictureSectorWidth; ++dx) colours.insert(Pixel(image, x + dx, y));
  }
  for (const auto& c : colours) EXPECT_TRUE(c[0] == c[1] && c[1] == c[2]) << "not grey";
  EXPECT_EQ(colours.size(), 2u) << "a hatch of two greys";
  const int strip = core::kNumPairs * kSpotPicturePairHeight;
  const auto often = Pixel(image, 0, strip);  // seen 10 times, the most
  const auto less = Pixel(image, 3 * kSpotPictureSectorWidth, strip + 1);  // seen 5 times
  EXPECT_EQ(often, (std::array<uint8_t, 3>{255, 255, 255}));
  EXPECT_LT(less[0], often[0]);
}

RgbImage DecodePng(const std::string& bytes) {
  RgbImage out;
  png_image image{};
  image.version = PNG_IMAGE_VERSION;
  if (!png_image_begin_read_from_memory(&image, bytes.data(), bytes.size())) return out;
  image.format = PNG_FORMAT_RGB;
  out.width = static_cast<int>(image.width);
  out.height = static_cast<int>(image.height);
  out.rgb.resize(PNG_IMAGE_SIZE(image));
  if (!png_image_finish_read(&image, nullptr, out.rgb.data(), 0, nullptr)) return {};
  return out;
}

TEST(SpotPicture, PngRoundTrips) {
  const RgbImage image = RenderSpotModel(TestModel());
  const std::string png = EncodePng(image);
  ASSERT_GT(png.size(), 8u);
  EXPECT_EQ(png.substr(1, 3), "PNG");
  const RgbImage back = DecodePng(png);
  EXPECT_EQ(back.width, image.width);
  EXPECT_EQ(back.height, image.height);
  EXPECT_TRUE(back.rgb == image.rgb);
}

TEST(SpotPicture, DecodesQueryValues) {
  EXPECT_EQ(DecodeQueryValue("living%20room"), "living room");
  EXPECT_EQ(DecodeQueryValue("a+b"), "a b");
  EXPECT_EQ(DecodeQueryValue("caf%C3%A9"), "caf\xC3\xA9");
  EXPECT_EQ(DecodeQueryValue("100%"), "100%");
  EXPECT_EQ(DecodeQueryValue("%zz%4"), "%zz%4");
}

// A service that answers ExportSpot with a fixed reply.
class FixedService : public Service {
 public:
  explicit FixedService(proto::Reply reply) : reply_(std::move(reply)) {}
  void Handle(uint64_t, const proto::Request& request, ReplyFn reply) override {
    asked_ = request.export_spot().name();
    reply(reply_);
  }
  std::string asked_;

 private:
  proto::Reply reply_;
};

struct Answer {
  int status = 0;
  std::string type, body;
};

Answer Ask(Service* service, const std::string& name) {
  Answer a;
  HandleSpotPictureRequest(service, 1, name, [&](int status, std::string type, std::string body) {
    a = {status, std::move(type), std::move(body)};
  });
  return a;
}

TEST(SpotPicture, AnswersThePictureOfAStoredSpot) {
  storage::Spot spot;
  spot.name = "sofa";
  spot.learned.self_confidence = 0.5;
  spot.model = TestModel();
  proto::Reply reply = OkReply(0);
  reply.mutable_export_spot()->set_file(storage::EncodeSpotFile(spot));
  FixedService service(reply);
  const Answer a = Ask(&service, "sofa");
  EXPECT_EQ(service.asked_, "sofa");
  ASSERT_EQ(a.status, 200) << a.body;
  EXPECT_EQ(a.type, "image/png");
  EXPECT_TRUE(DecodePng(a.body).rgb == RenderSpotModel(TestModel()).rgb);
}

TEST(SpotPicture, NamesTheProblemOtherwise) {
  FixedService missing(MakeReply(0, proto::Status::NOT_FOUND, "no spot 'attic'"));
  Answer a = Ask(&missing, "attic");
  EXPECT_EQ(a.status, 404);
  EXPECT_EQ(a.type, "application/json");
  EXPECT_THAT(a.body, HasSubstr("no spot 'attic'"));

  a = Ask(&missing, "");
  EXPECT_EQ(a.status, 400);
  EXPECT_THAT(a.body, HasSubstr("name=NAME"));

  proto::Reply garbage = OkReply(0);
  garbage.mutable_export_spot()->set_file("not a spot file");
  FixedService broken(garbage);
  a = Ask(&broken, "sofa");
  EXPECT_EQ(a.status, 500);
  EXPECT_THAT(a.body, HasSubstr("spot 'sofa'"));

  FixedService fault(MakeReply(0, proto::Status::FAILED_PRECONDITION, "the robot is in FAULT"));
  EXPECT_EQ(Ask(&fault, "sofa").status, 503);
}

}  // namespace
}  // namespace panoloc::daemon
