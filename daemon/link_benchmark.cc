// The robot link's cost per frame: encoding and decoding the pixel formats, and a whole
// lockstep round trip over loopback TCP (FrameRequest -> the robot serializes a frame -> the
// daemon parses, checks and decodes it), which is the latency a frame adds.
//
//   build/daemon/panoloc_link_benchmark

#include <benchmark/benchmark.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/read.hpp>
#include <boost/asio/write.hpp>
#include <random>
#include <thread>

#include "daemon/link_codec.h"
#include "daemon/link_robot.h"
#include "proto/framing.h"
#include "proto/link.pb.h"

namespace panoloc {
namespace {

namespace asio = boost::asio;
using tcp = asio::ip::tcp;

// A camera-like frame: smooth gradients with noise (JPEG sizes depend on content).
core::YCbCrImage TestImage() {
  core::YCbCrImage img(416, 320);
  std::mt19937 rng(1);
  std::normal_distribution<double> noise(0.0, 2.0);
  for (int y = 0; y < img.height; ++y) {
    for (int x = 0; x < img.width; ++x) {
      auto clamp = [](double v) { return static_cast<uint8_t>(std::clamp(v, 0.0, 255.0)); };
      img.Set(x, y,
              {clamp(60 + 120.0 * ((x / 52) % 2) + 0.2 * y + noise(rng)),
               clamp(128 + 40.0 * ((x / 80) % 3 - 1) + noise(rng)), clamp(128 + noise(rng))});
    }
  }
  return img;
}

link::Frame MakeFrame(link::PixelFormat format) {
  link::Frame f;
  f.set_width(416);
  f.set_height(320);
  f.set_pixel_format(format);
  link::EncodeImage(TestImage(), format, 90, f.mutable_data());
  f.mutable_joints()->set_head_pan(0.1);
  f.mutable_odometry()->set_x_m(0.2);
  return f;
}

void BM_Encode(benchmark::State& state) {
  const auto format = static_cast<link::PixelFormat>(state.range(0));
  const core::YCbCrImage img = TestImage();
  link::RobotMessage m;
  size_t bytes = 0;
  for (auto _ : state) {
    auto* f = m.mutable_frame();
    f->set_sequence(f->sequence() + 1);
    link::EncodeImage(img, format, 90, f->mutable_data());
    const std::string wire = wire::EncodeFrame(m);
    bytes = wire.size();
    benchmark::DoNotOptimize(wire.data());
  }
  state.counters["bytes"] = static_cast<double>(bytes);
}
BENCHMARK(BM_Encode)
    ->Arg(link::PIXEL_FORMAT_YCBCR444)
    ->Arg(link::PIXEL_FORMAT_YCBCR422)
    ->Arg(link::PIXEL_FORMAT_JPEG)
    ->Unit(benchmark::kMicrosecond);

void BM_Decode(benchmark::State& state) {
  const auto format = static_cast<link::PixelFormat>(state.range(0));
  link::RobotMessage m;
  *m.mutable_frame() = MakeFrame(format);
  const std::string wire = wire::EncodeFrame(m);
  core::YCbCrImage out;
  for (auto _ : state) {
    wire::FrameDecoder decoder;
    size_t used = 0;
    decoder.Feed(reinterpret_cast<const uint8_t*>(wire.data()), wire.size(), &used);
    link::RobotMessage parsed;
    parsed.ParseFromString(decoder.payload());
    const auto& f = parsed.frame();
    link::DecodeImage(f.pixel_format(), 416, 320, f.data(), &out);
    benchmark::DoNotOptimize(out.data.data());
  }
}
BENCHMARK(BM_Decode)
    ->Arg(link::PIXEL_FORMAT_YCBCR444)
    ->Arg(link::PIXEL_FORMAT_YCBCR422)
    ->Arg(link::PIXEL_FORMAT_JPEG)
    ->Unit(benchmark::kMicrosecond);

// The robot side of the round trip: answers every FrameRequest with a frame.
void RunRobot(uint16_t port, link::PixelFormat format) {
  asio::io_context io;
  tcp::socket socket(io);
  socket.connect({asio::ip::make_address("127.0.0.1"), port});
  socket.set_option(tcp::no_delay(true));
  link::RobotMessage hello;
  auto* h = hello.mutable_hello();
  h->set_link_version(link::kLinkVersion);
  h->set_robot_name("bench");
  h->mutable_camera()->set_width(416);
  h->mutable_camera()->set_height(320);
  h->mutable_camera()->set_horizontal_fov_deg(56.9);
  h->mutable_camera()->set_pixel_format(format);
  h->mutable_camera()->set_frame_period_s(1.0 / 30);
  h->set_frames_on_request(true);
  asio::write(socket, asio::buffer(wire::EncodeFrame(hello)));
  link::RobotMessage frame;
  *frame.mutable_frame() = MakeFrame(format);
  wire::FrameDecoder decoder;
  std::array<uint8_t, 4096> buf;
  boost::system::error_code ec;
  while (true) {
    const size_t n = socket.read_some(asio::buffer(buf), ec);
    if (ec) return;
    size_t off = 0;
    while (off < n) {
      size_t used = 0;
      const auto r = decoder.Feed(buf.data() + off, n - off, &used);
      off += used;
      if (r != wire::FrameDecoder::Result::kFrame) break;
      link::DaemonMessage m;
      m.ParseFromString(decoder.payload());
      if (!m.has_frame_request()) continue;
      auto* f = frame.mutable_frame();
      f->set_sequence(f->sequence() + 1);
      f->set_capture_time_s(f->sequence() / 30.0);
      asio::write(socket, asio::buffer(wire::EncodeFrame(frame)), ec);
      if (ec) return;
    }
  }
}

void BM_LockstepRoundTrip(benchmark::State& state) {
  const auto format = static_cast<link::PixelFormat>(state.range(0));
  daemon::LinkRobotOptions options;
  options.port = 0;
  std::string error;
  auto robot = daemon::MakeLinkRobot(options, &error);
  if (!robot) {
    state.SkipWithError(error.c_str());
    return;
  }
  const std::string d = robot->Describe();  // "link:127.0.0.1:PORT (waiting for a robot)"
  const auto colon = d.rfind(':', d.find(' '));
  const auto port = static_cast<uint16_t>(std::stoi(d.substr(colon + 1)));
  std::thread bot([&] { RunRobot(port, format); });
  robot->NextFrame();  // connected
  for (auto _ : state) {
    benchmark::DoNotOptimize(robot->NextFrame().image.data.data());
  }
  robot.reset();
  bot.join();
}
BENCHMARK(BM_LockstepRoundTrip)
    ->Arg(link::PIXEL_FORMAT_YCBCR444)
    ->Arg(link::PIXEL_FORMAT_JPEG)
    ->Unit(benchmark::kMicrosecond)
    ->UseRealTime();

}  // namespace
}  // namespace panoloc

BENCHMARK_MAIN();
