#ifndef PANOLOC_DAEMON_WEB_ASSETS_H_
#define PANOLOC_DAEMON_WEB_ASSETS_H_

// The web companion's files (web/), built into panolocd by daemon/embed_web.cmake.

#include <string>
#include <string_view>

namespace panoloc::daemon {

struct WebAsset {
  const char* name;  // "index.html"
  const char* content_type;
  std::string_view content;
};

// The file of that name (no directories), or null.
const WebAsset* FindWebAsset(const std::string& name);

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_WEB_ASSETS_H_
