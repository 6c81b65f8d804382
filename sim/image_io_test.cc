// The PNG and JPEG loaders (sim/image_io.h): a file and its bytes in memory decode the same,
// and damaged or oversized images are refused with a message naming them.

#include "sim/image_io.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>

namespace panoloc::sim {
namespace {

using ::testing::HasSubstr;

std::string ReadBytes(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  return {std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>()};
}

class ImageIoTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ =
        std::filesystem::temp_directory_path() / ("panoloc_image_io_" + std::to_string(::getpid()));
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }
  std::string Path(const std::string& name) const { return (dir_ / name).string(); }
  std::string Write(const std::string& name, const std::string& bytes) const {
    std::ofstream(Path(name), std::ios::binary) << bytes;
    return Path(name);
  }
  std::filesystem::path dir_;
};

RgbImage Gradient(int w, int h) {
  RgbImage img(w, h);
  for (int y = 0; y < h; ++y) {
    for (int x = 0; x < w; ++x) {
      uint8_t* p = img.Pixel(x, y);
      p[0] = static_cast<uint8_t>(x * 8);
      p[1] = static_cast<uint8_t>(y * 16);
      p[2] = static_cast<uint8_t>((x + y) * 4);
    }
  }
  return img;
}

TEST_F(ImageIoTest, APngFileAndItsBytesDecodeToTheImageSaved) {
  const RgbImage saved = Gradient(20, 10);
  std::string error;
  ASSERT_TRUE(SavePng(Path("a.png"), saved, &error)) << error;
  RgbImage from_file, from_bytes;
  ASSERT_TRUE(LoadImageFile(Path("a.png"), &from_file, &error)) << error;
  ASSERT_TRUE(LoadImageBytes(ReadBytes(Path("a.png")), "upload", &from_bytes, &error)) << error;
  EXPECT_EQ(from_file.width, 20);
  EXPECT_EQ(from_file.height, 10);
  EXPECT_EQ(from_file.data, saved.data);
  EXPECT_EQ(from_bytes.data, saved.data);
}

TEST_F(ImageIoTest, TheSeedJpegsOfTheFuzzCorpusDecode) {
  for (const char* name : {"ycbcr_32x24.jpg", "panorama_64x32.jpg"}) {
    const std::string bytes = ReadBytes(std::string(PANOLOC_FUZZ_CORPUS_DIR) + "/image/" + name);
    ASSERT_FALSE(bytes.empty()) << name;
    RgbImage img;
    std::string error;
    ASSERT_TRUE(LoadImageBytes(bytes, name, &img, &error)) << error;
    EXPECT_EQ(img.data.size(), static_cast<size_t>(img.width) * img.height * 3);
    RgbImage from_file;
    ASSERT_TRUE(LoadImageFile(Write(name, bytes), &from_file, &error)) << error;
    EXPECT_EQ(from_file.data, img.data);
  }
}

TEST_F(ImageIoTest, AnImageLargerThanTheLimitIsRefusedFromItsHeader) {
  std::string error;
  ASSERT_TRUE(SavePng(Path("a.png"), Gradient(20, 10), &error)) << error;
  RgbImage img;
  EXPECT_FALSE(LoadImageBytes(ReadBytes(Path("a.png")), "upload", &img, &error, 199));
  EXPECT_THAT(error, HasSubstr("upload: PNG size 20x10 exceeds the limit of 199 pixels"));
  EXPECT_TRUE(LoadImageBytes(ReadBytes(Path("a.png")), "upload", &img, &error, 200)) << error;
  const std::string jpeg =
      ReadBytes(std::string(PANOLOC_FUZZ_CORPUS_DIR) + "/image/ycbcr_32x24.jpg");
  EXPECT_FALSE(LoadImageBytes(jpeg, "j", &img, &error, 32 * 24 - 1));
  EXPECT_THAT(error, HasSubstr("j: JPEG size 32x24 exceeds the limit"));
}

TEST_F(ImageIoTest, DamagedAndForeignBytesAreRefusedNamingThem) {
  std::string error;
  RgbImage img;
  EXPECT_FALSE(LoadImageBytes("GIF89a", "g", &img, &error));
  EXPECT_EQ(error, "g: neither a PNG nor a JPEG file");
  EXPECT_FALSE(LoadImageBytes("\xff\xd8", "s", &img, &error));
  EXPECT_EQ(error, "s: too short to be an image");
  EXPECT_FALSE(LoadImageBytes(std::string("\xff\xd8\xff\xe0garbage", 11), "j", &img, &error));
  EXPECT_THAT(error, HasSubstr("j: broken JPEG"));
  ASSERT_TRUE(SavePng(Path("a.png"), Gradient(20, 10), &error)) << error;
  const std::string png = ReadBytes(Path("a.png"));
  EXPECT_FALSE(LoadImageBytes(png.substr(0, png.size() / 2), "p", &img, &error));
  EXPECT_THAT(error, HasSubstr("p: "));
  EXPECT_FALSE(LoadImageFile(Write("zeros", std::string(4096, '\0')), &img, &error));
  EXPECT_THAT(error, HasSubstr("zeros: neither a PNG nor a JPEG file"));
  EXPECT_FALSE(LoadImageFile(Path("missing.png"), &img, &error));
  EXPECT_THAT(error, HasSubstr("missing.png: cannot open"));
}

}  // namespace
}  // namespace panoloc::sim
