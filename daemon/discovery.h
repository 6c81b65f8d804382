#ifndef PANOLOC_DAEMON_DISCOVERY_H_
#define PANOLOC_DAEMON_DISCOVERY_H_

// The daemon's announcement on the local network: the DNS-SD service `_panoloc._tcp` over
// mDNS through the Avahi daemon, with the TXT record of client/discover.h (name, API version,
// web port, instance id), so that `panoloc discover` and apps find the robot and the web page
// opens as http://HOST.local:PORT/ (docs/clients.md, "Discovery"). Without a running Avahi
// daemon (or in a build without libavahi-client) the daemon simply is not announced.

#include <cstdint>
#include <memory>
#include <string>

#include "client/discover.h"

namespace panoloc::daemon {

struct AnnounceOptions {
  client::ServiceTxt txt;  // txt.name is also the service instance name
  uint16_t port = 0;       // the API's TCP port
  // Announce on the loopback interface only (the daemon listens on loopback: only this machine
  // can connect), instead of on every interface.
  bool loopback_only = false;
};

// Announces while it lives; the destructor withdraws the announcement.
class Announcer {
 public:
  virtual ~Announcer() = default;
};

// Starts announcing. Null when it cannot (no Avahi daemon, built without Avahi), with the
// reason in `*why`. A name that another service already has becomes "NAME #2" and so on; the
// outcome goes to the daemon's log.
std::unique_ptr<Announcer> StartAnnouncer(const AnnounceOptions& options, std::string* why);

// The host name of this machine (the default robot name), "panoloc" when it has none.
std::string DefaultAnnounceName();

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_DISCOVERY_H_
