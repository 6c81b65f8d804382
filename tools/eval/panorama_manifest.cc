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

ParsedManifest ParsePanoramaManifest(std::string_view text, const std::string& path) {
  ParsedManifest out;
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
      out.errors.emplace_back(number, where + err);
      continue;
    }
    if (!out.has_header) {
      out.has_header = true;
      if (cells != std::vector<std::string>{"image", "x_m", "y_m", "yaw_deg"}) {
        throw sim::WorldError(where + "the header must be \"image,x_m,y_m,yaw_deg\", got \"" +
                              line + "\"");
      }
      continue;
    }
    if (cells.size() != 4) {
      out.errors.emplace_back(number, where + "expected 4 columns (image,x_m,y_m,yaw_deg), got " +
                                          std::to_string(cells.size()));
      continue;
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
    if (!ok) continue;
    out.rows.push_back({number, cells[0], v[0], v[1], v[2]});
  }
  return out;
}

}  // namespace panoloc::eval
