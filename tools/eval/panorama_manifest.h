#ifndef PANOLOC_TOOLS_EVAL_PANORAMA_MANIFEST_H_
#define PANOLOC_TOOLS_EVAL_PANORAMA_MANIFEST_H_

// The text of a panorama manifest (docs/real-photos.md): a CSV file "image,x_m,y_m,yaw_deg"
// naming one 360-degree photo per capture point. Parsing only: no file is read here
// (LoadPanoramaManifest in panoset.h reads the manifest and its images).

#include <string>
#include <string_view>
#include <utility>
#include <vector>

namespace panoloc::eval {

// One row of a manifest: the image as written (relative to the manifest's folder unless
// absolute), the capture position and the yaw of the image's centre column.
struct ManifestRow {
  int line = 0;  // 1-based line of the manifest
  std::string image;
  double x_m = 0.0;
  double y_m = 0.0;
  double yaw_deg = 0.0;
};

struct ParsedManifest {
  bool has_header = false;
  std::vector<ManifestRow> rows;
  // Each refused row: its line and the message, which starts with "PATH:LINE: ".
  std::vector<std::pair<int, std::string>> errors;
};

// Parses a manifest's text (a UTF-8 byte order mark and RFC 4180 quoted fields are accepted;
// '#' lines and blank lines are skipped). `path` names the manifest in messages. Rows that are
// malformed (wrong column count, a number that is not finite or out of range: positions within
// 10 km, yaws within +-720 degrees, an empty image name) are collected in `errors`; a bad header
// throws sim::WorldError naming the line.
ParsedManifest ParsePanoramaManifest(std::string_view text, const std::string& path);

// One row of a query manifest (docs/real-photos.md): a perspective photo, its pinhole camera in
// pixels of that image, the world heading of its optical axis (the panorama manifest's yaw_deg
// convention), its pitch (up positive) and its capture position.
struct QueryRow {
  int line = 0;  // 1-based line of the manifest
  std::string image;
  double fx = 0.0, fy = 0.0, cx = 0.0, cy = 0.0;
  double yaw_deg = 0.0;
  double pitch_deg = 0.0;
  double x_m = 0.0;
  double y_m = 0.0;
};

struct ParsedQueryManifest {
  bool has_header = false;
  std::vector<QueryRow> rows;
  std::vector<std::pair<int, std::string>> errors;  // as ParsedManifest::errors
};

// Parses a query manifest "image,fx,fy,cx,cy,yaw_deg,pitch_deg,x_m,y_m" as
// ParsePanoramaManifest does its manifest. Refused rows (in `errors`): a wrong column count, a
// number that is not finite, fx or fy not in (0, 1e5] pixels, cx or cy negative or over 1e5,
// yaw beyond +-720 degrees, pitch beyond +-90, a position beyond 10 km, an empty image name.
// Whether cx, cy lie inside the image is checked when the image is read (LoadQueryManifest).
// A bad header throws sim::WorldError naming the line.
ParsedQueryManifest ParseQueryManifest(std::string_view text, const std::string& path);

// Splits one CSV line into fields (RFC 4180), trimming blanks around each. False with a
// message on an unterminated quote.
bool SplitCsvLine(const std::string& line, std::vector<std::string>* cells, std::string* error);

// A whole string as a number in the C locale ("1.5", "-2e3"); false for anything else.
bool ParseNumber(const std::string& s, double* out);

}  // namespace panoloc::eval

#endif  // PANOLOC_TOOLS_EVAL_PANORAMA_MANIFEST_H_
