// `panoloc discover` (docs/clients.md, "Discovery").

#include <cmath>
#include <cstdlib>
#include <iostream>

#include "client/cli.h"
#include "client/discover.h"

namespace panoloc::client {

const char* const kDiscoverUsage =
    "Usage: panoloc discover [--timeout SECONDS] [--json]\n"
    "\n"
    "List the panolocd daemons that announce themselves on the local network (mDNS/DNS-SD\n"
    "service _panoloc._tcp, through the Avahi daemon): name, host, address and port to\n"
    "--connect to, API version and the web page. Waits up to --timeout seconds (default 3),\n"
    "less once every answer is in. --json prints one JSON array ([] when none was found).\n"
    "Exit codes: 0 (also when none was found), 1 usage error, 2 the Avahi daemon is not\n"
    "running (or this panoloc was built without discovery).\n";

int RunDiscover(const std::vector<std::string>& argv) {
  double timeout_s = 3.0;
  bool json = false;
  for (size_t i = 0; i < argv.size(); ++i) {
    const std::string& a = argv[i];
    if (a == "--help" || a == "-h") {
      std::cout << kDiscoverUsage;
      return cli::kExitOk;
    }
    if (a == "--json") {
      json = true;
    } else if (a == "--timeout") {
      if (i + 1 >= argv.size()) {
        std::cerr << "panoloc discover: --timeout needs SECONDS\n" << kDiscoverUsage;
        return cli::kExitUsage;
      }
      const std::string& v = argv[++i];
      char* end = nullptr;
      timeout_s = std::strtod(v.c_str(), &end);
      if (v.empty() || *end != '\0' || !std::isfinite(timeout_s) || timeout_s < 0 ||
          timeout_s > 3600) {
        std::cerr << "panoloc discover: --timeout must be 0..3600 seconds, got '" << v << "'\n";
        return cli::kExitUsage;
      }
    } else {
      std::cerr << "panoloc discover: unexpected argument '" << a << "'\n" << kDiscoverUsage;
      return cli::kExitUsage;
    }
  }
  const BrowseResult result = Browse(timeout_s);
  if (!result.error.empty()) {
    std::cerr << "panoloc discover: " << result.error << "\n";
    return cli::kExitConnection;
  }
  if (json) {
    std::cout << RobotsToJson(result.robots).dump() << "\n";
  } else {
    std::cout << FormatRobots(result.robots, timeout_s);
  }
  return cli::kExitOk;
}

}  // namespace panoloc::client
