#include "sim/image_io.h"

#include <jpeglib.h>
#include <png.h>

#include <cerrno>
#include <csetjmp>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string_view>

namespace panoloc::sim {
namespace {

struct FileCloser {
  void operator()(FILE* f) const {
    if (f != nullptr) std::fclose(f);
  }
};
using FilePtr = std::unique_ptr<FILE, FileCloser>;

constexpr uint32_t kMaxSide = 32768;

// A size message when `width` x `height` is not 1..kMaxSide on each side or exceeds `max_pixels`.
std::string CheckSize(const std::string& name, const char* kind, uint32_t width, uint32_t height,
                      size_t max_pixels) {
  const std::string size = std::to_string(width) + "x" + std::to_string(height);
  if (width == 0 || height == 0 || width > kMaxSide || height > kMaxSide) {
    return name + ": " + kind + " size " + size + " is out of range (1..32768)";
  }
  if (static_cast<size_t>(width) * height > max_pixels) {
    return name + ": " + kind + " size " + size + " exceeds the limit of " +
           std::to_string(max_pixels) + " pixels";
  }
  return {};
}

bool LoadPng(std::string_view bytes, const std::string& name, RgbImage* image, std::string* error,
             size_t max_pixels) {
  png_image png;
  std::memset(&png, 0, sizeof(png));
  png.version = PNG_IMAGE_VERSION;
  if (!png_image_begin_read_from_memory(&png, bytes.data(), bytes.size())) {
    *error = name + ": not a readable PNG: " + png.message;
    return false;
  }
  png.format = PNG_FORMAT_RGB;
  if (std::string e = CheckSize(name, "PNG", png.width, png.height, max_pixels); !e.empty()) {
    *error = e;
    png_image_free(&png);
    return false;
  }
  RgbImage out(static_cast<int>(png.width), static_cast<int>(png.height));
  if (!png_image_finish_read(&png, nullptr, out.data.data(), 0, nullptr)) {
    *error = name + ": broken PNG: " + png.message;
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

void IgnoreJpegMessage(j_common_ptr, int) {}

bool LoadJpeg(std::string_view bytes, const std::string& name, RgbImage* image, std::string* error,
              size_t max_pixels) {
  jpeg_decompress_struct cinfo;
  JpegErrorManager err;
  cinfo.err = jpeg_std_error(&err.base);
  err.base.error_exit = JpegErrorExit;
  err.base.emit_message = IgnoreJpegMessage;
  err.message[0] = '\0';
  // Everything that must be released after a longjmp lives outside this frame's automatic
  // variables that change after setjmp.
  RgbImage* volatile out = new RgbImage();
  std::string* volatile size_error = new std::string();
  if (setjmp(err.jump)) {
    jpeg_destroy_decompress(&cinfo);
    delete out;
    delete size_error;
    *error = name + ": broken JPEG: " + err.message;
    return false;
  }
  jpeg_create_decompress(&cinfo);
  jpeg_mem_src(&cinfo, reinterpret_cast<const unsigned char*>(bytes.data()),
               static_cast<unsigned long>(bytes.size()));
  jpeg_read_header(&cinfo, TRUE);
  cinfo.out_color_space = JCS_RGB;
  *size_error = CheckSize(name, "JPEG", cinfo.image_width, cinfo.image_height, max_pixels);
  if (size_error->empty()) {
    jpeg_start_decompress(&cinfo);
    if (cinfo.output_components != 3 || cinfo.output_width != cinfo.image_width ||
        cinfo.output_height != cinfo.image_height) {
      *size_error = name + ": unsupported JPEG layout";
    }
  }
  if (!size_error->empty()) {
    jpeg_destroy_decompress(&cinfo);
    *error = *size_error;
    delete out;
    delete size_error;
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
  delete size_error;
  return true;
}

const unsigned char kPngMagic[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};

bool IsPng(const unsigned char* magic, size_t size) {
  return size >= 8 && std::memcmp(magic, kPngMagic, 8) == 0;
}

bool IsJpeg(const unsigned char* magic, size_t size) {
  return size >= 3 && magic[0] == 0xff && magic[1] == 0xd8 && magic[2] == 0xff;
}

}  // namespace

bool LoadImageBytes(std::string_view bytes, const std::string& name, RgbImage* image,
                    std::string* error, size_t max_pixels) {
  const auto* magic = reinterpret_cast<const unsigned char*>(bytes.data());
  if (bytes.size() < 3) {
    *error = name + ": too short to be an image";
    return false;
  }
  if (IsPng(magic, bytes.size())) return LoadPng(bytes, name, image, error, max_pixels);
  if (IsJpeg(magic, bytes.size())) return LoadJpeg(bytes, name, image, error, max_pixels);
  *error = name + ": neither a PNG nor a JPEG file";
  return false;
}

bool LoadImageFile(const std::string& path, RgbImage* image, std::string* error) {
  FilePtr file(std::fopen(path.c_str(), "rb"));
  if (!file) {
    *error = path + ": cannot open: " + std::strerror(errno);
    return false;
  }
  // The first bytes say what it is, before anything large is read (e.g. /dev/zero is neither).
  std::string bytes(8, '\0');
  bytes.resize(std::fread(bytes.data(), 1, bytes.size(), file.get()));
  const auto* magic = reinterpret_cast<const unsigned char*>(bytes.data());
  if (bytes.size() >= 3 && !IsPng(magic, bytes.size()) && !IsJpeg(magic, bytes.size())) {
    *error = path + ": neither a PNG nor a JPEG file";
    return false;
  }
  char buf[1 << 16];
  for (size_t n; (n = std::fread(buf, 1, sizeof(buf), file.get())) > 0;) {
    if (bytes.size() + n > kMaxImageFileBytes) {
      *error = path + ": larger than " + std::to_string(kMaxImageFileBytes >> 20) +
               " MiB, too large for an image";
      return false;
    }
    bytes.append(buf, n);
  }
  if (std::ferror(file.get())) {
    *error = path + ": cannot read: " + std::strerror(errno);
    return false;
  }
  return LoadImageBytes(bytes, path, image, error);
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
