#ifndef PANOLOC_CLIENT_DISCOVER_H_
#define PANOLOC_CLIENT_DISCOVER_H_

// Finding panolocd on the network: the DNS-SD service `_panoloc._tcp` that panolocd announces
// over mDNS with Avahi (daemon/discovery.h), its TXT record, and the browse behind
// `panoloc discover` (docs/clients.md, "Discovery").

#include <cstdint>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

namespace panoloc::client {

// The DNS-SD service type.
inline constexpr const char* kServiceType = "_panoloc._tcp";

// What a daemon says about itself in its TXT record: "name=NAME", "api=MAJOR.MINOR",
// "web=PORT" (only when it serves the web page) and "id=INSTANCE".
struct ServiceTxt {
  std::string name;        // the robot's name (the host name by default)
  uint32_t api_major = 0;  // 0: not given
  uint32_t api_minor = 0;
  uint16_t web_port = 0;    // 0: no web page
  std::string instance_id;  // changes with every daemon run
};

// The TXT strings of `txt` (each "key=value", at most 255 bytes: a longer name is cut).
std::vector<std::string> BuildTxt(const ServiceTxt& txt);
// Reads the strings of a TXT record; unknown keys and malformed values are ignored (a value
// that does not parse leaves the field at its default) and `*problems` (when not null) gets one
// entry per ignored string, naming it.
ServiceTxt ParseTxt(const std::vector<std::string>& strings,
                    std::vector<std::string>* problems = nullptr);

// One announcement found on the network, per address.
struct FoundRobot {
  std::string name;          // the TXT name, else the service instance name
  std::string service_name;  // the DNS-SD instance name ("kitchen-robot", "kitchen-robot #2")
  std::string host;          // the mDNS host name ("robot.local")
  std::string address;       // numeric, IPv6 link-local ones with %INTERFACE
  uint16_t port = 0;         // the API's TCP port
  std::string interface;     // network interface it was seen on ("eth0", "lo")
  bool ipv6 = false;
  bool local = false;  // announced by this machine
  ServiceTxt txt;
};

// "ADDRESS:PORT" ("[ADDRESS]:PORT" for IPv6) as `panoloc --connect` takes it.
std::string ConnectString(const FoundRobot& robot);
// Sorted by name, then address; one entry per (service, address, port).
void SortAndDeduplicate(std::vector<FoundRobot>* robots);
// The list as `discover --json` prints it: an array, `[]` when empty.
nlohmann::json RobotsToJson(const std::vector<FoundRobot>& robots);
// The robot's web page: http:// on a loopback address, https:// beyond it (where the daemon
// speaks TLS only); empty without a web port.
std::string WebUrl(const FoundRobot& robot);
// The list as a table for a person; a line saying none were found when empty.
std::string FormatRobots(const std::vector<FoundRobot>& robots, double waited_s);

struct BrowseResult {
  // Empty when the browse ran; else why it could not (no Avahi daemon, built without Avahi).
  std::string error;
  std::vector<FoundRobot> robots;
};

// Whether this build can browse (it was built with libavahi-client).
bool DiscoveryBuiltIn();
// Browses `_panoloc._tcp` for up to `timeout_s` seconds: it ends earlier once Avahi has
// reported everything it knows and every found service is resolved.
BrowseResult Browse(double timeout_s);

// `panoloc discover [--timeout S] [--json]` (client/cli.cc); returns the exit code.
int RunDiscover(const std::vector<std::string>& argv);
extern const char* const kDiscoverUsage;

}  // namespace panoloc::client

#endif  // PANOLOC_CLIENT_DISCOVER_H_
