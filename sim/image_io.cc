#include "sim/image_io.h"

#include <jpeglib.h>
#include <png.h>

#include <cerrno>
#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <memory>

namespace panoloc::sim {
namespace {

struct FileCloser {
  void operator()(FILE* f) const {
    if (f != nullptr) std::fclose(f);
  }
};
using FilePtr = std::unique_ptr<FILE, FileCloser>;

bool LoadPng(const std::string& path, RgbImage* image, std::string* error) {
  png_image png;
  std::memset(&png, 0, sizeof(png));
  png.version = PNG_IMAGE_VERSION;
  if (!png_image_begin_read_from_file(&png, path.c_str())) {
    *error = path + ": not a readable PNG: " + png.message;
    return false;
  }
  png.format = PNG_FORMAT_RGB;
  if (png.width == 0 || png.height == 0 || png.width > 32768 || png.height > 32768) {
    *error = path + ": PNG size " + std::to_string(png.width) + "x" + std::to_string(png.height) +
             " is out of range (1..32768)";
    png_image_free(&png);
    return false;
  }
  RgbImage out(static_cast<int>(png.width), static_cast<int>(png.height));
  if (!png_image_finish_read(&png, nullptr, out.data.data(), 0, nullptr)) {
    *error = path + ": broken PNG: " + png.message;
    png_image_free(&png);
    return false;
  }
  *image = std::move(out);
  return true;
}

struct JpegErrorManager {
  jpeg_error_mgr base;
  std::jmp_buf jump;
  char message[JMSG_LENGTH_MAX];
};

void JpegErrorExit(j_common_ptr cinfo) {
  auto* mgr = reinterpret_cast<JpegErrorManager*>(cinfo->err);
  (*cinfo->err->format_message)(cinfo, mgr->message);
  std::longjmp(mgr->jump, 1);
}

bool LoadJpeg(const std::string& path, RgbImage* image, std::string* error) {
  FilePtr file(std::fopen(path.c_str(), "rb"));
  if (!file) {
    *error = path + ": cannot open: " + std::strerror(errno);
    return false;
  }
  jpeg_decompress_struct cinfo;
  JpegErrorManager err;
  cinfo.err = jpeg_std_error(&err.base);
  err.base.error_exit = JpegErrorExit;
  err.message[0] = '\0';
  // Everything that must be released after a longjmp lives outside this frame's automatic
  // variables that change after setjmp.
  RgbImage* volatile out = new RgbImage();
  if (setjmp(err.jump)) {
    jpeg_destroy_decompress(&cinfo);
    delete out;
    *error = path + ": broken JPEG: " + err.message;
    return false;
  }
  jpeg_create_decompress(&cinfo);
  jpeg_stdio_src(&cinfo, file.get());
  jpeg_read_header(&cinfo, TRUE);
  cinfo.out_color_space = JCS_RGB;
  jpeg_start_decompress(&cinfo);
  if (cinfo.output_components != 3 || cinfo.output_width == 0 || cinfo.output_height == 0 ||
      cinfo.output_width > 32768 || cinfo.output_height > 32768) {
    jpeg_destroy_decompress(&cinfo);
    delete out;
    *error = path + ": unsupported JPEG layout";
    return false;
  }
  *out = RgbImage(static_cast<int>(cinfo.output_width), static_cast<int>(cinfo.output_height));
  while (cinfo.output_scanline < cinfo.output_height) {
    JSAMPROW row = out->Pixel(0, static_cast<int>(cinfo.output_scanline));
    jpeg_read_scanlines(&cinfo, &row, 1);
  }
  jpeg_finish_decompress(&cinfo);
  jpeg_destroy_decompress(&cinfo);
  *image = std::move(*out);
  delete out;
  return true;
}

}  // namespace

bool LoadImageFile(const std::string& path, RgbImage* image, std::string* error) {
  unsigned char magic[8] = {0};
  {
    FilePtr file(std::fopen(path.c_str(), "rb"));
    if (!file) {
      *error = path + ": cannot open: " + std::strerror(errno);
      return false;
    }
    if (std::fread(magic, 1, sizeof(magic), file.get()) < 3) {
      *error = path + ": too short to be an image";
      return false;
    }
  }
  static const unsigned char kPng[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (std::memcmp(magic, kPng, 8) == 0) return LoadPng(path, image, error);
  if (magic[0] == 0xff && magic[1] == 0xd8 && magic[2] == 0xff) {
    return LoadJpeg(path, image, error);
  }
  *error = path + ": neither a PNG nor a JPEG file";
  return false;
}

bool SavePng(const std::string& path, const RgbImage& image, std::string* error) {
  if (image.width <= 0 || image.height <= 0 ||
      image.data.size() != static_cast<size_t>(image.width) * image.height * 3) {
    *error = path + ": image is empty or inconsistent";
    return false;
  }
  png_image png;
  std::memset(&png, 0, sizeof(png));
  png.version = PNG_IMAGE_VERSION;
  png.width = static_cast<png_uint_32>(image.width);
  png.height = static_cast<png_uint_32>(image.height);
  png.format = PNG_FORMAT_RGB;
  if (!png_image_write_to_file(&png, path.c_str(), 0, image.data.data(), 0, nullptr)) {
    *error = path + ": cannot write PNG: " + png.message;
    png_image_free(&png);
    return false;
  }
  return true;
}

RgbImage ToRgb(const core::YCbCrImage& image) {
  RgbImage out(image.width, image.height);
  for (int y = 0; y < image.height; ++y) {
    for (int x = 0; x < image.width; ++x) {
      uint8_t* p = out.Pixel(x, y);
      core::YCbCrToRgb(image.At(x, y), &p[0], &p[1], &p[2]);
    }
  }
  return out;
}

}  // namespace panoloc::sim
