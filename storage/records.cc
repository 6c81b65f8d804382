#include "storage/records.h"

#include <string>

namespace panoloc::storage {
namespace {

constexpr size_t kMaxNameBytes = 128;

// Length of the UTF-8 sequence starting at s[i], or 0 when it is not valid UTF-8 (overlong
// forms, surrogates and code points above U+10FFFF are invalid).
size_t Utf8SequenceLength(const std::string& s, size_t i) {
  const auto byte = [&](size_t k) { return static_cast<unsigned char>(s[k]); };
  const unsigned char c = byte(i);
  if (c < 0x80) return 1;
  size_t n = 0;
  uint32_t cp = 0;
  if ((c & 0xE0) == 0xC0) {
    n = 2;
    cp = c & 0x1F;
  } else if ((c & 0xF0) == 0xE0) {
    n = 3;
    cp = c & 0x0F;
  } else if ((c & 0xF8) == 0xF0) {
    n = 4;
    cp = c & 0x07;
  } else {
    return 0;
  }
  if (i + n > s.size()) return 0;
  for (size_t k = 1; k < n; ++k) {
    if ((byte(i + k) & 0xC0) != 0x80) return 0;
    cp = (cp << 6) | (byte(i + k) & 0x3F);
  }
  static constexpr uint32_t kMin[] = {0, 0, 0x80, 0x800, 0x10000};
  if (cp < kMin[n] || cp > 0x10FFFF || (cp >= 0xD800 && cp <= 0xDFFF)) return 0;
  return n;
}

}  // namespace

Status ValidateName(const std::string& name, const char* what) {
  if (name.empty()) return InvalidArgumentError(std::string(what) + " is empty");
  if (name.size() > kMaxNameBytes) {
    return InvalidArgumentError(std::string(what) + " is " + std::to_string(name.size()) +
                                " bytes long; at most " + std::to_string(kMaxNameBytes) +
                                " are allowed");
  }
  for (size_t i = 0; i < name.size();) {
    const unsigned char c = static_cast<unsigned char>(name[i]);
    if (c < 0x20 || c == 0x7F) {
      return InvalidArgumentError(std::string(what) + " contains a control character at byte " +
                                  std::to_string(i));
    }
    const size_t n = Utf8SequenceLength(name, i);
    if (n == 0) {
      return InvalidArgumentError(std::string(what) + " is not valid UTF-8 (at byte " +
                                  std::to_string(i) + ")");
    }
    i += n;
  }
  if (name.front() == ' ' || name.back() == ' ') {
    return InvalidArgumentError(std::string(what) + " '" + name + "' starts or ends with a space");
  }
  return OkStatus();
}

}  // namespace panoloc::storage
