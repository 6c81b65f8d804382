#include "daemon/discovery.h"

#include <unistd.h>

#include <climits>

#include "daemon/log.h"

#ifdef PANOLOC_HAVE_AVAHI
#include <avahi-client/client.h>
#include <avahi-client/publish.h>
#include <avahi-common/alternative.h>
#include <avahi-common/error.h>
#include <avahi-common/malloc.h>
#include <avahi-common/thread-watch.h>
#include <ifaddrs.h>
#include <net/if.h>
#endif

namespace panoloc::daemon {

std::string DefaultAnnounceName() {
  char host[HOST_NAME_MAX + 1] = {};
  if (::gethostname(host, sizeof(host) - 1) != 0 || host[0] == '\0') return "panoloc";
  std::string name = host;
  // The host part only ("robot" of "robot.example.org").
  if (const auto dot = name.find('.'); dot != std::string::npos && dot > 0) name.resize(dot);
  return name;
}

#ifdef PANOLOC_HAVE_AVAHI

namespace {

// A DNS label holds at most 63 bytes; cut at a UTF-8 character boundary.
std::string ServiceName(const std::string& name) {
  if (name.size() <= 63) return name;
  size_t cut = 63;
  while (cut > 0 && (static_cast<unsigned char>(name[cut]) & 0xC0) == 0x80) --cut;
  return name.substr(0, cut);
}

AvahiIfIndex LoopbackInterface() {
  AvahiIfIndex index = AVAHI_IF_UNSPEC;
  ifaddrs* list = nullptr;
  if (::getifaddrs(&list) != 0) return index;
  for (ifaddrs* a = list; a; a = a->ifa_next) {
    if ((a->ifa_flags & IFF_LOOPBACK) && a->ifa_name) {
      index = static_cast<AvahiIfIndex>(::if_nametoindex(a->ifa_name));
      if (index > 0) break;
      index = AVAHI_IF_UNSPEC;
    }
  }
  ::freeifaddrs(list);
  return index;
}

class AvahiAnnouncer : public Announcer {
 public:
  explicit AvahiAnnouncer(const AnnounceOptions& options)
      : options_(options), service_name_(ServiceName(options.txt.name)) {
    if (service_name_.empty()) service_name_ = "panoloc";
    if (options.loopback_only) interface_ = LoopbackInterface();
  }

  ~AvahiAnnouncer() override {
    if (poll_) avahi_threaded_poll_stop(poll_);
    if (client_) avahi_client_free(client_);  // also frees the entry group: withdrawn
    if (poll_) avahi_threaded_poll_free(poll_);
  }

  std::string Start() {
    poll_ = avahi_threaded_poll_new();
    if (!poll_) return "cannot start the Avahi event loop";
    // NO_FAIL: without a running Avahi daemon the client waits for one to appear (a robot
    // that boots panolocd before avahi-daemon is announced all the same).
    int error = 0;
    client_ = avahi_client_new(avahi_threaded_poll_get(poll_), AVAHI_CLIENT_NO_FAIL,
                               &AvahiAnnouncer::OnClient, this, &error);
    if (!client_) {
      return std::string("cannot reach the Avahi daemon (") + avahi_strerror(error) + ")";
    }
    if (avahi_client_get_state(client_) == AVAHI_CLIENT_CONNECTING) {
      Log(LogLevel::kInfo,
          "discovery: not announced yet: the Avahi daemon is not running (announced once it "
          "starts)");
    }
    if (avahi_threaded_poll_start(poll_) < 0) return "cannot start the Avahi thread";
    return {};
  }

 private:
  static void OnClient(AvahiClient* client, AvahiClientState state, void* userdata) {
    auto* self = static_cast<AvahiAnnouncer*>(userdata);
    switch (state) {
      case AVAHI_CLIENT_S_RUNNING:
        self->Register(client);
        break;
      case AVAHI_CLIENT_S_COLLISION:
      case AVAHI_CLIENT_S_REGISTERING:
        // The host name changes: withdraw, and register again once the client runs.
        if (self->group_) avahi_entry_group_reset(self->group_);
        break;
      case AVAHI_CLIENT_FAILURE:
        if (avahi_client_errno(client) == AVAHI_ERR_DISCONNECTED) {
          // The Avahi daemon stopped: wait for it again with a new client (as avahi-publish).
          Log(LogLevel::kInfo,
              "discovery: the Avahi daemon stopped; announced again once it is back");
          self->group_ = nullptr;  // freed with the client
          avahi_client_free(client);
          int error = 0;
          self->client_ =
              avahi_client_new(avahi_threaded_poll_get(self->poll_), AVAHI_CLIENT_NO_FAIL,
                               &AvahiAnnouncer::OnClient, self, &error);
          if (!self->client_) {
            Log(LogLevel::kWarning,
                std::string("discovery: no longer announced: ") + avahi_strerror(error));
          }
        } else {
          Log(LogLevel::kWarning, std::string("discovery: no longer announced: ") +
                                      avahi_strerror(avahi_client_errno(client)));
        }
        break;
      default:
        break;
    }
  }

  static void OnGroup(AvahiEntryGroup* group, AvahiEntryGroupState state, void* userdata) {
    auto* self = static_cast<AvahiAnnouncer*>(userdata);
    switch (state) {
      case AVAHI_ENTRY_GROUP_ESTABLISHED:
        Log(LogLevel::kInfo, "discovery: announced as '" + self->service_name_ + "' (" +
                                 client::kServiceType + ", port " +
                                 std::to_string(self->options_.port) +
                                 (self->options_.loopback_only ? ", loopback only" : "") + ")");
        break;
      case AVAHI_ENTRY_GROUP_COLLISION: {
        char* next = avahi_alternative_service_name(self->service_name_.c_str());
        Log(LogLevel::kInfo, "discovery: the name '" + self->service_name_ +
                                 "' is taken on the network; trying '" + next + "'");
        self->service_name_ = next;
        avahi_free(next);
        self->Register(avahi_entry_group_get_client(group));
        break;
      }
      case AVAHI_ENTRY_GROUP_FAILURE:
        Log(LogLevel::kWarning,
            std::string("discovery: the announcement failed: ") +
                avahi_strerror(avahi_client_errno(avahi_entry_group_get_client(group))));
        break;
      default:
        break;
    }
  }

  void Register(AvahiClient* client) {
    if (!group_) {
      group_ = avahi_entry_group_new(client, &AvahiAnnouncer::OnGroup, this);
      if (!group_) {
        Log(LogLevel::kWarning, std::string("discovery: cannot announce: ") +
                                    avahi_strerror(avahi_client_errno(client)));
        return;
      }
    }
    avahi_entry_group_reset(group_);
    AvahiStringList* txt = nullptr;
    for (const std::string& s : client::BuildTxt(options_.txt)) {
      txt = avahi_string_list_add(txt, s.c_str());
    }
    int rc = avahi_entry_group_add_service_strlst(
        group_, interface_, AVAHI_PROTO_UNSPEC, static_cast<AvahiPublishFlags>(0),
        service_name_.c_str(), client::kServiceType, nullptr, nullptr, options_.port, txt);
    avahi_string_list_free(txt);
    if (rc == AVAHI_ERR_COLLISION) {
      char* next = avahi_alternative_service_name(service_name_.c_str());
      service_name_ = next;
      avahi_free(next);
      return Register(client);
    }
    if (rc >= 0) rc = avahi_entry_group_commit(group_);
    if (rc < 0) {
      Log(LogLevel::kWarning,
          "discovery: cannot announce '" + service_name_ + "': " + avahi_strerror(rc));
    }
  }

  AnnounceOptions options_;
  std::string service_name_;
  AvahiIfIndex interface_ = AVAHI_IF_UNSPEC;
  AvahiThreadedPoll* poll_ = nullptr;
  AvahiClient* client_ = nullptr;
  AvahiEntryGroup* group_ = nullptr;
};

}  // namespace

std::unique_ptr<Announcer> StartAnnouncer(const AnnounceOptions& options, std::string* why) {
  auto announcer = std::make_unique<AvahiAnnouncer>(options);
  if (std::string e = announcer->Start(); !e.empty()) {
    if (why) *why = e;
    return nullptr;
  }
  return announcer;
}

#else  // !PANOLOC_HAVE_AVAHI

std::unique_ptr<Announcer> StartAnnouncer(const AnnounceOptions&, std::string* why) {
  if (why) *why = "this panolocd was built without discovery (libavahi-client-dev)";
  return nullptr;
}

#endif  // PANOLOC_HAVE_AVAHI

}  // namespace panoloc::daemon
