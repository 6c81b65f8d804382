#ifndef PANOLOC_TESTS_RAW_CONNECTION_H_
#define PANOLOC_TESTS_RAW_CONNECTION_H_

// A raw TCP connection for protocol tests: sends arbitrary bytes and reads framed envelopes with
// a timeout, using the client library's codec (proto/framing.h).

#include <sys/socket.h>
#include <sys/time.h>

#include <boost/asio/connect.hpp>
#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <boost/asio/read.hpp>
#include <boost/asio/write.hpp>
#include <chrono>
#include <optional>
#include <string>

#include "proto/api.pb.h"
#include "proto/framing.h"

namespace panoloc::testing {

class RawConnection {
 public:
  RawConnection(const std::string& host, uint16_t port,
                std::chrono::milliseconds timeout = std::chrono::seconds(10))
      : socket_(io_) {
    boost::asio::ip::tcp::endpoint ep(boost::asio::ip::make_address(host), port);
    boost::system::error_code ec;
    socket_.connect(ep, ec);
    connected_ = !ec;
    timeval tv{};
    tv.tv_sec = timeout.count() / 1000;
    tv.tv_usec = (timeout.count() % 1000) * 1000;
    ::setsockopt(socket_.native_handle(), SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof(tv));
  }

  bool connected() const { return connected_; }

  bool SendBytes(const std::string& bytes) {
    boost::system::error_code ec;
    boost::asio::write(socket_, boost::asio::buffer(bytes), ec);
    return !ec;
  }

  bool SendRequest(const proto::Request& request) {
    proto::Envelope env;
    *env.mutable_request() = request;
    return SendBytes(wire::EncodeFrame(env));
  }

  // The next envelope, or empty on timeout, EOF or a bad frame.
  std::optional<proto::Envelope> Read() {
    while (true) {
      if (pos_ < buffer_.size()) {
        size_t used = 0;
        auto r = decoder_.Feed(reinterpret_cast<const uint8_t*>(buffer_.data() + pos_),
                               buffer_.size() - pos_, &used);
        pos_ += used;
        if (r == wire::FrameDecoder::Result::kFrame) {
          proto::Envelope env;
          if (!env.ParseFromString(decoder_.payload())) return std::nullopt;
          return env;
        }
        if (r != wire::FrameDecoder::Result::kNeedMore) return std::nullopt;
      }
      char chunk[65536];
      const ssize_t n = ::recv(socket_.native_handle(), chunk, sizeof(chunk), 0);
      if (n <= 0) return std::nullopt;
      buffer_.assign(chunk, static_cast<size_t>(n));
      pos_ = 0;
    }
  }

  // The next reply (events are skipped), or empty.
  std::optional<proto::Reply> ReadReply() {
    while (auto env = Read()) {
      if (env->has_reply()) return env->reply();
    }
    return std::nullopt;
  }

  // True when the peer closed the connection (EOF or reset) within the receive timeout.
  bool WaitClosed() {
    char chunk[4096];
    while (true) {
      const ssize_t n = ::recv(socket_.native_handle(), chunk, sizeof(chunk), 0);
      if (n == 0) return true;
      if (n < 0) return errno == ECONNRESET;
    }
  }

  // Sends Hello and returns the reply.
  std::optional<proto::Reply> Hello(uint32_t major, uint32_t minor, const std::string& token,
                                    uint64_t id = 1) {
    proto::Request r;
    r.set_id(id);
    r.mutable_hello()->set_api_major(major);
    r.mutable_hello()->set_api_minor(minor);
    r.mutable_hello()->set_token(token);
    if (!SendRequest(r)) return std::nullopt;
    return ReadReply();
  }

 private:
  boost::asio::io_context io_;
  boost::asio::ip::tcp::socket socket_;
  bool connected_ = false;
  wire::FrameDecoder decoder_;
  std::string buffer_;
  size_t pos_ = 0;
};

}  // namespace panoloc::testing

#endif  // PANOLOC_TESTS_RAW_CONNECTION_H_
