// Pixel formats of the robot link: raw YCbCr 4:4:4 and 4:2:2, and JPEG through libjpeg, which
// decodes straight to YCbCr (JPEG's own colour space), so no colour conversion is involved.

#include "daemon/link_codec.h"

#include <jpeglib.h>

#include <csetjmp>
#include <cstdio>
#include <cstdlib>
#include <sstream>
#include <vector>

namespace panoloc::link {
namespace {

// Room for libjpeg's message and our prefix.
constexpr size_t kMessageSize = JMSG_LENGTH_MAX + 32;

struct JpegError {
  jpeg_error_mgr mgr;
  std::jmp_buf jump;
  char message[JMSG_LENGTH_MAX];
};

void OnJpegError(j_common_ptr cinfo) {
  auto* err = reinterpret_cast<JpegError*>(cinfo->err);
  (*cinfo->err->format_message)(cinfo, err->message);
  std::longjmp(err->jump, 1);
}

void IgnoreJpegMessage(j_common_ptr, int) {}

// No C++ objects with destructors live in these two functions' frames across setjmp.
bool CompressJpeg(const uint8_t* pixels, int width, int height, int quality, unsigned char** out,
                  unsigned long* out_size, char* message) {
  jpeg_compress_struct cinfo;
  JpegError err;
  cinfo.err = jpeg_std_error(&err.mgr);
  err.mgr.error_exit = OnJpegError;
  if (setjmp(err.jump)) {
    std::snprintf(message, kMessageSize, "%s", err.message);
    jpeg_destroy_compress(&cinfo);
    return false;
  }
  jpeg_create_compress(&cinfo);
  jpeg_mem_dest(&cinfo, out, out_size);
  cinfo.image_width = static_cast<JDIMENSION>(width);
  cinfo.image_height = static_cast<JDIMENSION>(height);
  cinfo.input_components = 3;
  cinfo.in_color_space = JCS_YCbCr;
  jpeg_set_defaults(&cinfo);
  jpeg_set_quality(&cinfo, quality, TRUE);
  jpeg_start_compress(&cinfo, TRUE);
  while (cinfo.next_scanline < cinfo.image_height) {
    JSAMPROW row =
        const_cast<JSAMPROW>(pixels + static_cast<size_t>(cinfo.next_scanline) * width * 3);
    jpeg_write_scanlines(&cinfo, &row, 1);
  }
  jpeg_finish_compress(&cinfo);
  jpeg_destroy_compress(&cinfo);
  return true;
}

// Decodes into `pixels` (width * height * 3 bytes, already sized) after checking the size.
bool DecompressJpeg(const unsigned char* data, unsigned long size, int width, int height,
                    uint8_t* pixels, uint8_t* row_buffer, char* message) {
  jpeg_decompress_struct cinfo;
  JpegError err;
  cinfo.err = jpeg_std_error(&err.mgr);
  err.mgr.error_exit = OnJpegError;
  err.mgr.emit_message = IgnoreJpegMessage;
  if (setjmp(err.jump)) {
    std::snprintf(message, kMessageSize, "corrupt JPEG: %s", err.message);
    jpeg_destroy_decompress(&cinfo);
    return false;
  }
  jpeg_create_decompress(&cinfo);
  jpeg_mem_src(&cinfo, data, size);
  jpeg_read_header(&cinfo, TRUE);
  if (static_cast<int>(cinfo.image_width) != width ||
      static_cast<int>(cinfo.image_height) != height) {
    std::snprintf(message, kMessageSize, "JPEG is %ux%u, the camera is %dx%d", cinfo.image_width,
                  cinfo.image_height, width, height);
    jpeg_destroy_decompress(&cinfo);
    return false;
  }
  const bool grey = cinfo.num_components == 1;
  cinfo.out_color_space = grey ? JCS_GRAYSCALE : JCS_YCbCr;
  jpeg_start_decompress(&cinfo);
  while (cinfo.output_scanline < cinfo.output_height) {
    uint8_t* dst = pixels + static_cast<size_t>(cinfo.output_scanline) * width * 3;
    JSAMPROW row = grey ? row_buffer : dst;
    jpeg_read_scanlines(&cinfo, &row, 1);
    if (grey) {
      for (int x = 0; x < width; ++x) {
        dst[3 * x] = row_buffer[x];
        dst[3 * x + 1] = 128;
        dst[3 * x + 2] = 128;
      }
    }
  }
  jpeg_finish_decompress(&cinfo);
  jpeg_destroy_decompress(&cinfo);
  return true;
}

}  // namespace

std::string PixelFormatName(PixelFormat format) {
  switch (format) {
    case PIXEL_FORMAT_YCBCR444:
      return "YCbCr 4:4:4";
    case PIXEL_FORMAT_YCBCR422:
      return "YCbCr 4:2:2";
    case PIXEL_FORMAT_JPEG:
      return "JPEG";
    default:
      return "unspecified";
  }
}

std::string EncodeImage(const core::YCbCrImage& image, PixelFormat format, int jpeg_quality,
                        std::string* data) {
  if (!image.IsConsistent()) return "the image's buffer does not match its size";
  const size_t n = static_cast<size_t>(image.width) * image.height;
  switch (format) {
    case PIXEL_FORMAT_YCBCR444:
      data->assign(image.data.begin(), image.data.end());
      return {};
    case PIXEL_FORMAT_YCBCR422: {
      if (image.width % 2 != 0) return "YCbCr 4:2:2 needs an even width";
      data->resize(n * 2);
      const uint8_t* s = image.data.data();
      char* d = data->data();
      for (size_t i = 0; i < n; i += 2, s += 6, d += 4) {
        d[0] = static_cast<char>(s[0]);
        d[1] = static_cast<char>((s[1] + s[4] + 1) / 2);
        d[2] = static_cast<char>(s[3]);
        d[3] = static_cast<char>((s[2] + s[5] + 1) / 2);
      }
      return {};
    }
    case PIXEL_FORMAT_JPEG: {
      if (jpeg_quality < 1 || jpeg_quality > 100) return "JPEG quality must be 1..100";
      unsigned char* out = nullptr;
      unsigned long size = 0;
      char message[kMessageSize] = {};
      const bool ok = CompressJpeg(image.data.data(), image.width, image.height, jpeg_quality, &out,
                                   &size, message);
      if (ok) data->assign(reinterpret_cast<const char*>(out), size);
      std::free(out);
      return ok ? std::string() : std::string("JPEG encoding failed: ") + message;
    }
    default:
      return "unknown pixel format " + std::to_string(static_cast<int>(format));
  }
}

std::string DecodeImage(PixelFormat format, int width, int height, const std::string& data,
                        core::YCbCrImage* image) {
  if (width <= 0 || height <= 0) return "frame size must be positive";
  const size_t n = static_cast<size_t>(width) * height;
  auto wrong_size = [&](size_t expected) {
    std::ostringstream msg;
    msg << PixelFormatName(format) << " frame of " << width << "x" << height << " has "
        << data.size() << " bytes, expected " << expected;
    return msg.str();
  };
  image->width = width;
  image->height = height;
  image->data.resize(n * 3);
  switch (format) {
    case PIXEL_FORMAT_YCBCR444:
      if (data.size() != n * 3) return wrong_size(n * 3);
      std::copy(data.begin(), data.end(), image->data.begin());
      return {};
    case PIXEL_FORMAT_YCBCR422: {
      if (width % 2 != 0) return "YCbCr 4:2:2 needs an even width";
      if (data.size() != n * 2) return wrong_size(n * 2);
      const auto* s = reinterpret_cast<const uint8_t*>(data.data());
      uint8_t* d = image->data.data();
      for (size_t i = 0; i < n; i += 2, s += 4, d += 6) {
        d[0] = s[0];
        d[1] = s[1];
        d[2] = s[3];
        d[3] = s[2];
        d[4] = s[1];
        d[5] = s[3];
      }
      return {};
    }
    case PIXEL_FORMAT_JPEG: {
      if (data.empty()) return "empty JPEG frame";
      std::vector<uint8_t> row(static_cast<size_t>(width));
      char message[kMessageSize] = {};
      if (!DecompressJpeg(reinterpret_cast<const unsigned char*>(data.data()), data.size(), width,
                          height, image->data.data(), row.data(), message)) {
        return message;
      }
      return {};
    }
    default:
      return "unknown pixel format " + std::to_string(static_cast<int>(format));
  }
}

JointStates ToLink(const core::JointState& j, double time_s) {
  JointStates out;
  out.set_time_s(time_s);
  out.set_neck_tilt(j.neck_tilt);
  out.set_head_pan(j.head_pan);
  out.set_head_tilt(j.head_tilt);
  out.set_body_roll(j.body_roll);
  out.set_body_pitch(j.body_pitch);
  out.set_head_pan_rate(j.head_pan_rate);
  return out;
}

core::JointState FromLink(const JointStates& j) {
  core::JointState out;
  out.neck_tilt = j.neck_tilt();
  out.head_pan = j.head_pan();
  out.head_tilt = j.head_tilt();
  out.body_roll = j.body_roll();
  out.body_pitch = j.body_pitch();
  out.head_pan_rate = j.head_pan_rate();
  return out;
}

}  // namespace panoloc::link
