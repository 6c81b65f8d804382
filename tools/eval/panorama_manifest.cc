#include "tools/eval/panorama_manifest.h"

#include <algorithm>
#include <cmath>
#include <locale>
#include <sstream>

#include "sim/world.h"

namespace panoloc::eval {
namespace {

constexpr double kMaxPositionM = 1e4;
constexpr double kMaxYawDeg = 720.0;
// fx, fy: a focal length of at least a thousandth of a pixel (positive), pixel quantities below
// 1e5.
constexpr double kMinFocalPx = 1e-3;
constexpr double kMaxPixels = 1e5;

}  // namespace

bool ParseNumber(const std::string& s, double* out) {
  if (s.empty()) return false;
  std::istringstream in(s);
  in.imbue(std::locale::classic());
  in >> *out;
  return in && in.peek() == std::char_traits<char>::eof();
}

bool SplitCsvLine(const std::string& line, std::vector<std::string>* cells, std::string* error) {
  cells->clear();
  std::string cell;
  bool quoted = false;
  for (size_t i = 0; i < line.size(); ++i) {
    const char c = line[i];
    if (quoted) {
      if (c == '"' && i + 1 < line.size() && line[i + 1] == '"') {
        cell += '"';
        ++i;
      } else if (c == '"') {
        quoted = false;
      } else {
        cell += c;
      }
    } else if (c == '"' && std::all_of(cell.begin(), cell.end(),
                                       [](char x) { return x == ' ' || x == '\t'; })) {
      cell.clear();
      quoted = true;
    } else if (c == ',') {
      cells->push_back(cell);
      cell.clear();
    } else {
      cell += c;
    }
  }
  if (quoted) {
    *error = "a quoted field has no closing quote";
    return false;
  }
  cells->push_back(cell);
  for (std::string& s : *cells) {
    const auto b = s.find_first_not_of(" \t\r");
    const auto e = s.find_last_not_of(" \t\r");
    s = b == std::string::npos ? "" : s.substr(b, e - b + 1);
  }
  return true;
}

namespace {

// Every non-blank, non-comment line of a manifest split into cells; the first is the header,
// which must be `header` (else sim::WorldError). `row` gets each later line's number, its
// "PATH:LINE: " prefix and cells. Returns whether a header was seen.
template <typename RowFn>
bool ForEachCsvRow(std::string_view text, const std::string& path,
                   const std::vector<std::string>& header,
                   std::vector<std::pair<int, std::string>>* errors, RowFn row) {
  bool has_header = false;
  int number = 0;
  size_t pos = 0;
  while (pos < text.size()) {
    const size_t end = std::min(text.find('\n', pos), text.size());
    std::string line(text.substr(pos, end - pos));
    pos = end + 1;
    ++number;
    if (number == 1 && line.rfind("\xEF\xBB\xBF", 0) == 0) line = line.substr(3);
    if (!line.empty() && line.back() == '\r') line.pop_back();
    const auto first = line.find_first_not_of(" \t");
    if (first == std::string::npos || line[first] == '#') continue;
    const std::string where = path + ":" + std::to_string(number) + ": ";
    std::vector<std::string> cells;
    std::string err;
    if (!SplitCsvLine(line, &cells, &err)) {
      errors->emplace_back(number, where + err);
      continue;
    }
    if (!has_header) {
      has_header = true;
      if (cells != header) {
        std::string h;
        for (const auto& c : header) h += (h.empty() ? "" : ",") + c;
        throw sim::WorldError(where + "the header must be \"" + h + "\", got \"" + line + "\"");
      }
      continue;
    }
    row(number, where, cells);
  }
  return has_header;
}

// cells[index] as a number within [lo, hi]; else an error "NAME: ..." and false.
bool NumberCell(const std::vector<std::string>& cells, size_t index, const char* name, double lo,
                double hi, const char* unit, int number, const std::string& where,
                std::vector<std::pair<int, std::string>>* errors, double* out) {
  if (!ParseNumber(cells[index], out) || !std::isfinite(*out)) {
    errors->emplace_back(number, where + name + ": not a number: \"" + cells[index] + "\"");
    return false;
  }
  if (*out < lo || *out > hi) {
    std::ostringstream m;
    m << where << name << ": " << cells[index] << " is out of range (" << lo << " to " << hi << unit
      << ")";
    errors->emplace_back(number, m.str());
    return false;
  }
  return true;
}

}  // namespace

ParsedManifest ParsePanoramaManifest(std::string_view text, const std::string& path) {
  ParsedManifest out;
  out.has_header = ForEachCsvRow(
      text, path, {"image", "x_m", "y_m", "yaw_deg"}, &out.errors,
      [&](int number, const std::string& where, const std::vector<std::string>& cells) {
        if (cells.size() != 4) {
          out.errors.emplace_back(number, where +
                                              "expected 4 columns (image,x_m,y_m,yaw_deg), got " +
                                              std::to_string(cells.size()));
          return;
        }
        double v[3];
        static const char* kNames[] = {"x_m", "y_m", "yaw_deg"};
        bool ok = true;
        for (int k = 0; k < 3; ++k) {
          const double limit = k < 2 ? kMaxPositionM : kMaxYawDeg;
          if (!ParseNumber(cells[k + 1], &v[k]) || !std::isfinite(v[k])) {
            out.errors.emplace_back(number,
                                    where + kNames[k] + ": not a number: \"" + cells[k + 1] + "\"");
            ok = false;
          } else if (std::abs(v[k]) > limit) {
            std::ostringstream m;
            m << where << kNames[k] << ": " << cells[k + 1] << " is out of range (at most " << limit
              << (k < 2 ? " m" : " degrees") << " either way)";
            out.errors.emplace_back(number, m.str());
            ok = false;
          }
        }
        if (cells[0].empty()) {
          out.errors.emplace_back(number, where + "image: empty");
          ok = false;
        }
        if (ok) out.rows.push_back({number, cells[0], v[0], v[1], v[2]});
      });
  return out;
}

ParsedQueryManifest ParseQueryManifest(std::string_view text, const std::string& path) {
  ParsedQueryManifest out;
  static const std::vector<std::string> kHeader = {"image",   "fx",        "fy",  "cx", "cy",
                                                   "yaw_deg", "pitch_deg", "x_m", "y_m"};
  out.has_header = ForEachCsvRow(
      text, path, kHeader, &out.errors,
      [&](int number, const std::string& where, const std::vector<std::string>& cells) {
        if (cells.size() != kHeader.size()) {
          out.errors.emplace_back(
              number, where +
                          "expected 9 columns (image,fx,fy,cx,cy,yaw_deg,pitch_deg,x_m,y_m), got " +
                          std::to_string(cells.size()));
          return;
        }
        QueryRow r;
        r.line = number;
        r.image = cells[0];
        struct Field {
          double* value;
          double lo, hi;
          const char* unit;
        };
        const Field fields[] = {{&r.fx, kMinFocalPx, kMaxPixels, " pixels"},
                                {&r.fy, kMinFocalPx, kMaxPixels, " pixels"},
                                {&r.cx, 0.0, kMaxPixels, " pixels"},
                                {&r.cy, 0.0, kMaxPixels, " pixels"},
                                {&r.yaw_deg, -kMaxYawDeg, kMaxYawDeg, " degrees"},
                                {&r.pitch_deg, -90.0, 90.0, " degrees"},
                                {&r.x_m, -kMaxPositionM, kMaxPositionM, " m"},
                                {&r.y_m, -kMaxPositionM, kMaxPositionM, " m"}};
        bool ok = true;
        for (size_t k = 0; k < std::size(fields); ++k) {
          const Field& f = fields[k];
          ok &= NumberCell(cells, k + 1, kHeader[k + 1].c_str(), f.lo, f.hi, f.unit, number, where,
                           &out.errors, f.value);
        }
        if (cells[0].empty()) {
          out.errors.emplace_back(number, where + "image: empty");
          ok = false;
        }
        if (ok) out.rows.push_back(std::move(r));
      });
  return out;
}

}  // namespace panoloc::eval
