#ifndef PANOLOC_DAEMON_SPOT_PICTURE_H_
#define PANOLOC_DAEMON_SPOT_PICTURE_H_

// A learned spot's panorama model as a picture (the web page's "spot model", docs/web.md): one
// column per sector, 4 pixels wide, from the spot's reference direction counter-clockwise (80
// sectors: 320 pixels, the full circle); one row per ordered colour pair (from class i to class
// j, row 10 i + j), 2 pixels high, whose brightness (a dark-blue-to-yellow scale) is the
// expected frequency bin of that transition in that sector: the mean of bins 0..4 weighted by
// the model's counts (equation 2), 0 dark, 4 bright. Below them a strip of 8 pixels shows how
// often each sector was seen (grey, brighter for more). A sector never seen is drawn as a
// grey hatch.

#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "core/panorama_model.h"
#include "daemon/service.h"

namespace panoloc::daemon {

inline constexpr int kSpotPictureSectorWidth = 4;
inline constexpr int kSpotPicturePairHeight = 2;
inline constexpr int kSpotPictureSeenHeight = 8;

struct RgbImage {
  int width = 0;
  int height = 0;
  std::vector<uint8_t> rgb;  // row-major, 3 bytes per pixel
};

RgbImage RenderSpotModel(const core::PanoramaModel& model);
// The image as a PNG file's bytes.
std::string EncodePng(const RgbImage& image);

// Answers a request for the picture of spot `name` (the gateway's GET /api/spot.png?name=):
// asks `service` for the spot's export file (ExportSpot, on behalf of `session_id`), decodes
// it and draws it. `done(http_status, content_type, body)` gets the PNG (200), or JSON
// {"error": ...} naming the problem: 404 no such spot, 400 no name, 500 a file that does not
// decode, 503 the daemon refused (e.g. a fault).
using PictureDone =
    std::function<void(int http_status, std::string content_type, std::string body)>;
void HandleSpotPictureRequest(Service* service, uint64_t session_id, const std::string& name,
                              PictureDone done);

// Decodes %XX and '+' of a URL query value ("living%20room" -> "living room"); malformed
// escapes are kept as they are.
std::string DecodeQueryValue(const std::string& value);

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_SPOT_PICTURE_H_
