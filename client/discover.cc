#include "client/discover.h"

#include <net/if.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <iomanip>
#include <iostream>
#include <sstream>
#include <tuple>

#ifdef PANOLOC_HAVE_AVAHI
#include <avahi-client/client.h>
#include <avahi-client/lookup.h>
#include <avahi-common/error.h>
#include <avahi-common/malloc.h>
#include <avahi-common/simple-watch.h>
#endif

namespace panoloc::client {

namespace {

constexpr size_t kMaxTxtString = 255;  // DNS character-string limit

bool ParseUint32(const std::string& text, uint64_t max, uint64_t* out) {
  if (text.empty() || text.size() > 10) return false;
  uint64_t v = 0;
  for (char c : text) {
    if (c < '0' || c > '9') return false;
    v = v * 10 + static_cast<uint64_t>(c - '0');
  }
  if (v > max) return false;
  *out = v;
  return true;
}

}  // namespace

std::vector<std::string> BuildTxt(const ServiceTxt& txt) {
  std::vector<std::string> out;
  std::string name = "name=" + txt.name;
  if (name.size() > kMaxTxtString) {
    // Cut at a UTF-8 character boundary.
    size_t cut = kMaxTxtString;
    while (cut > 5 && (static_cast<unsigned char>(name[cut]) & 0xC0) == 0x80) --cut;
    name.resize(cut);
  }
  out.push_back(name);
  out.push_back("api=" + std::to_string(txt.api_major) + "." + std::to_string(txt.api_minor));
  if (txt.web_port != 0) out.push_back("web=" + std::to_string(txt.web_port));
  if (!txt.instance_id.empty()) out.push_back("id=" + txt.instance_id.substr(0, 64));
  return out;
}

ServiceTxt ParseTxt(const std::vector<std::string>& strings, std::vector<std::string>* problems) {
  ServiceTxt txt;
  auto problem = [&](const std::string& s, const std::string& why) {
    if (problems) problems->push_back("'" + s + "': " + why);
  };
  for (const std::string& s : strings) {
    const auto eq = s.find('=');
    if (eq == std::string::npos) {
      problem(s, "not key=value");
      continue;
    }
    const std::string key = s.substr(0, eq);
    const std::string value = s.substr(eq + 1);
    if (key == "name") {
      txt.name = value;
    } else if (key == "api") {
      const auto dot = value.find('.');
      uint64_t major = 0, minor = 0;
      if (dot == std::string::npos || !ParseUint32(value.substr(0, dot), 0xFFFFFFFFu, &major) ||
          !ParseUint32(value.substr(dot + 1), 0xFFFFFFFFu, &minor)) {
        problem(s, "the API version is not MAJOR.MINOR");
        continue;
      }
      txt.api_major = static_cast<uint32_t>(major);
      txt.api_minor = static_cast<uint32_t>(minor);
    } else if (key == "web") {
      uint64_t port = 0;
      if (!ParseUint32(value, 65535, &port) || port == 0) {
        problem(s, "the web port is not 1..65535");
        continue;
      }
      txt.web_port = static_cast<uint16_t>(port);
    } else if (key == "id") {
      txt.instance_id = value;
    } else {
      problem(s, "unknown key");
    }
  }
  return txt;
}

std::string ConnectString(const FoundRobot& robot) {
  const std::string host =
      robot.address.find(':') != std::string::npos ? "[" + robot.address + "]" : robot.address;
  return host + ":" + std::to_string(robot.port);
}

void SortAndDeduplicate(std::vector<FoundRobot>* robots) {
  auto key = [](const FoundRobot& r) {
    return std::tie(r.name, r.service_name, r.ipv6, r.address, r.port);
  };
  std::sort(robots->begin(), robots->end(),
            [&](const FoundRobot& a, const FoundRobot& b) { return key(a) < key(b); });
  robots->erase(
      std::unique(robots->begin(), robots->end(),
                  [&](const FoundRobot& a, const FoundRobot& b) { return key(a) == key(b); }),
      robots->end());
}

nlohmann::json RobotsToJson(const std::vector<FoundRobot>& robots) {
  nlohmann::json out = nlohmann::json::array();
  for (const FoundRobot& r : robots) {
    nlohmann::json j = {{"name", r.name},
                        {"service_name", r.service_name},
                        {"host", r.host},
                        {"address", r.address},
                        {"port", r.port},
                        {"connect", ConnectString(r)},
                        {"interface", r.interface},
                        {"protocol", r.ipv6 ? "IPv6" : "IPv4"},
                        {"local", r.local},
                        {"api_major", r.txt.api_major},
                        {"api_minor", r.txt.api_minor},
                        {"web_port", r.txt.web_port},
                        {"web_url", WebUrl(r)},
                        {"daemon_instance_id", r.txt.instance_id}};
    out.push_back(std::move(j));
  }
  return out;
}

std::string WebUrl(const FoundRobot& r) {
  if (r.txt.web_port == 0) return {};
  const std::string port = std::to_string(r.txt.web_port);
  const bool loopback = r.address.rfind("127.", 0) == 0 || r.address == "::1";
  // Beyond loopback the daemon serves its page over TLS only (docs/security.md).
  if (loopback) {
    return "http://" + (r.ipv6 ? "[" + r.address + "]" : r.address) + ":" + port + "/";
  }
  return "https://" + r.host + ":" + port + "/";
}

std::string FormatRobots(const std::vector<FoundRobot>& robots, double waited_s) {
  std::ostringstream out;
  if (robots.empty()) {
    out << "no panolocd found on the network (browsed " << kServiceType << " for up to "
        << std::fixed << std::setprecision(1) << waited_s << " s)\n";
    return out.str();
  }
  size_t name_w = 4, host_w = 4, addr_w = 7;
  for (const FoundRobot& r : robots) {
    name_w = std::max(name_w, r.name.size());
    host_w = std::max(host_w, r.host.size());
    addr_w = std::max(addr_w, ConnectString(r).size());
  }
  out << std::left << std::setw(static_cast<int>(name_w)) << "NAME"
      << "  " << std::setw(static_cast<int>(host_w)) << "HOST"
      << "  " << std::setw(static_cast<int>(addr_w)) << "CONNECT"
      << "  " << std::setw(5) << "API"
      << "  WEB\n";
  for (const FoundRobot& r : robots) {
    const std::string api = r.txt.api_major == 0 ? "?"
                                                 : std::to_string(r.txt.api_major) + "." +
                                                       std::to_string(r.txt.api_minor);
    out << std::setw(static_cast<int>(name_w)) << r.name << "  "
        << std::setw(static_cast<int>(host_w)) << r.host << "  "
        << std::setw(static_cast<int>(addr_w)) << ConnectString(r) << "  " << std::setw(5) << api
        << "  " << (r.txt.web_port == 0 ? std::string("-") : WebUrl(r)) << "\n";
  }
  return out.str();
}

#ifdef PANOLOC_HAVE_AVAHI

bool DiscoveryBuiltIn() { return true; }

namespace {

struct BrowseState {
  AvahiSimplePoll* poll = nullptr;
  int pending_resolvers = 0;
  bool all_for_now = false;
  std::string failure;
  std::vector<FoundRobot> robots;
};

std::string InterfaceName(AvahiIfIndex index) {
  char name[IF_NAMESIZE] = {};
  if (index >= 0 && if_indextoname(static_cast<unsigned>(index), name)) return name;
  return index >= 0 ? std::to_string(index) : std::string();
}

void OnResolved(AvahiServiceResolver* resolver, AvahiIfIndex interface, AvahiProtocol protocol,
                AvahiResolverEvent event, const char* name, const char*, const char*,
                const char* host_name, const AvahiAddress* address, uint16_t port,
                AvahiStringList* txt, AvahiLookupResultFlags flags, void* userdata) {
  auto* state = static_cast<BrowseState*>(userdata);
  if (event == AVAHI_RESOLVER_FOUND && address) {
    FoundRobot r;
    r.service_name = name ? name : "";
    r.host = host_name ? host_name : "";
    char text[AVAHI_ADDRESS_STR_MAX] = {};
    avahi_address_snprint(text, sizeof(text), address);
    r.address = text;
    r.ipv6 = protocol == AVAHI_PROTO_INET6;
    r.interface = InterfaceName(interface);
    if (r.ipv6 && r.address.rfind("fe80:", 0) == 0 && !r.interface.empty()) {
      r.address += "%" + r.interface;  // link-local: only reachable through that interface
    }
    r.port = port;
    r.local = (flags & AVAHI_LOOKUP_RESULT_LOCAL) != 0;
    std::vector<std::string> strings;
    for (AvahiStringList* s = txt; s; s = avahi_string_list_get_next(s)) {
      strings.emplace_back(reinterpret_cast<const char*>(avahi_string_list_get_text(s)),
                           avahi_string_list_get_size(s));
    }
    r.txt = ParseTxt(strings);
    r.name = r.txt.name.empty() ? r.service_name : r.txt.name;
    state->robots.push_back(std::move(r));
  }
  // A service that cannot be resolved (gone again, or no answer) is left out.
  avahi_service_resolver_free(resolver);
  --state->pending_resolvers;
}

void OnBrowse(AvahiServiceBrowser* browser, AvahiIfIndex interface, AvahiProtocol protocol,
              AvahiBrowserEvent event, const char* name, const char* type, const char* domain,
              AvahiLookupResultFlags, void* userdata) {
  auto* state = static_cast<BrowseState*>(userdata);
  AvahiClient* client = avahi_service_browser_get_client(browser);
  switch (event) {
    case AVAHI_BROWSER_NEW:
      if (avahi_service_resolver_new(client, interface, protocol, name, type, domain,
                                     AVAHI_PROTO_UNSPEC, static_cast<AvahiLookupFlags>(0),
                                     OnResolved, state)) {
        ++state->pending_resolvers;
      }
      break;
    case AVAHI_BROWSER_ALL_FOR_NOW:
      state->all_for_now = true;
      break;
    case AVAHI_BROWSER_FAILURE:
      state->failure =
          std::string("browsing failed: ") + avahi_strerror(avahi_client_errno(client));
      break;
    default:
      break;
  }
}

void OnClient(AvahiClient* client, AvahiClientState state, void* userdata) {
  if (state == AVAHI_CLIENT_FAILURE) {
    auto* s = static_cast<BrowseState*>(userdata);
    s->failure =
        std::string("lost the Avahi daemon: ") + avahi_strerror(avahi_client_errno(client));
  }
}

}  // namespace

BrowseResult Browse(double timeout_s) {
  BrowseResult result;
  BrowseState state;
  state.poll = avahi_simple_poll_new();
  if (!state.poll) {
    result.error = "cannot start the Avahi event loop";
    return result;
  }
  int error = 0;
  AvahiClient* client =
      avahi_client_new(avahi_simple_poll_get(state.poll), static_cast<AvahiClientFlags>(0),
                       OnClient, &state, &error);
  if (!client) {
    result.error = std::string("cannot browse: the Avahi daemon is not running (") +
                   avahi_strerror(error) + "); start it with `systemctl start avahi-daemon`";
    avahi_simple_poll_free(state.poll);
    return result;
  }
  AvahiServiceBrowser* browser =
      avahi_service_browser_new(client, AVAHI_IF_UNSPEC, AVAHI_PROTO_UNSPEC, kServiceType, nullptr,
                                static_cast<AvahiLookupFlags>(0), OnBrowse, &state);
  if (!browser) {
    result.error = std::string("cannot browse: ") + avahi_strerror(avahi_client_errno(client));
  } else {
    const auto deadline = std::chrono::steady_clock::now() +
                          std::chrono::milliseconds(static_cast<int64_t>(timeout_s * 1000.0));
    while (state.failure.empty() && !(state.all_for_now && state.pending_resolvers == 0)) {
      const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(
                            deadline - std::chrono::steady_clock::now())
                            .count();
      if (left <= 0) break;
      if (avahi_simple_poll_iterate(state.poll, static_cast<int>(std::min<int64_t>(left, 100))) !=
          0) {
        break;
      }
    }
    result.error = state.failure;
  }
  avahi_client_free(client);  // frees the browser and the resolvers still running
  avahi_simple_poll_free(state.poll);
  result.robots = std::move(state.robots);
  SortAndDeduplicate(&result.robots);
  return result;
}

#else  // !PANOLOC_HAVE_AVAHI

bool DiscoveryBuiltIn() { return false; }

BrowseResult Browse(double) {
  BrowseResult result;
  result.error =
      "this panoloc was built without discovery (it needs libavahi-client-dev at build time)";
  return result;
}

#endif  // PANOLOC_HAVE_AVAHI

}  // namespace panoloc::client
