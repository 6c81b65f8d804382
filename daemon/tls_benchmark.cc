// What TLS costs a client of the API, over loopback against the real server with a service that
// answers at once: a GetStatus round trip on an open session, and a whole connect (TCP, TLS
// handshake with the pin check, Hello), each plain and TLS. CPU time is the whole process's
// (client and server threads).
//
//   build/daemon/panoloc_tls_benchmark

#include <benchmark/benchmark.h>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ssl/context.hpp>
#include <filesystem>
#include <thread>

#include "client/client.h"
#include "daemon/server.h"
#include "daemon/tls.h"

namespace panoloc {
namespace {

class StatusService : public daemon::Service {
 public:
  void Handle(uint64_t, const proto::Request& request, daemon::ReplyFn reply) override {
    proto::Reply r = daemon::OkReply(request.id());
    if (request.has_get_status()) r.mutable_get_status()->set_state(proto::ENGINE_STATE_IDLE);
    reply(std::move(r));
  }
};

// One server with TLS on loopback (which also takes plain clients), for the whole program.
struct Fixture {
  Fixture() {
    dir = std::filesystem::temp_directory_path() / "panoloc-tls-benchmark";
    std::filesystem::remove_all(dir);
    std::string error;
    daemon::TlsIdentity identity;
    if (!daemon::LoadOrCreateTlsIdentity(dir.string(), &identity, &error)) std::abort();
    fingerprint = identity.fingerprint;
    daemon::ServerOptions options;
    options.address = "127.0.0.1";
    options.port = 0;
    options.tls = daemon::MakeTlsServerContext(identity, &error);
    options.max_sessions = 4096;
    server = std::make_unique<daemon::Server>(io, options, &service);
    if (!server->Start().empty()) std::abort();
    thread = std::thread([this] { io.run(); });
  }
  ~Fixture() {
    boost::asio::post(io, [this] { server->Stop(); });
    io.stop();
    thread.join();
    std::filesystem::remove_all(dir);
  }
  std::unique_ptr<client::SocketClient> Connect(bool tls) {
    client::ConnectOptions o;
    o.host = "127.0.0.1";
    o.port = server->port();
    if (tls) o.fingerprint = fingerprint;
    std::unique_ptr<client::SocketClient> c;
    if (!client::SocketClient::Connect(o, &c).ok()) std::abort();
    return c;
  }

  std::filesystem::path dir;
  std::string fingerprint;
  StatusService service;
  boost::asio::io_context io;
  std::unique_ptr<daemon::Server> server;
  std::thread thread;
};

Fixture& TheFixture() {
  static Fixture f;
  return f;
}

void BM_StatusRoundTrip(benchmark::State& state) {
  auto c = TheFixture().Connect(state.range(0) != 0);
  proto::GetStatusReply status;
  for (auto _ : state) {
    if (!c->GetStatus(&status).ok()) state.SkipWithError("status failed");
  }
  state.SetLabel(state.range(0) ? "tls" : "plain");
}
BENCHMARK(BM_StatusRoundTrip)->Arg(0)->Arg(1)->UseRealTime()->MeasureProcessCPUTime();

void BM_ConnectAndHello(benchmark::State& state) {
  Fixture& f = TheFixture();
  for (auto _ : state) {
    auto c = f.Connect(state.range(0) != 0);
    benchmark::DoNotOptimize(c.get());
  }
  state.SetLabel(state.range(0) ? "tls" : "plain");
}
BENCHMARK(BM_ConnectAndHello)->Arg(0)->Arg(1)->UseRealTime()->MeasureProcessCPUTime();

}  // namespace
}  // namespace panoloc

BENCHMARK_MAIN();
