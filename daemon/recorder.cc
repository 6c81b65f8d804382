// MCAP (https://mcap.dev/spec), the small part a recorder needs: magic, Header, Schema,
// Channel and Message records, DataEnd, Footer, magic. No chunks, no summary (readers index
// the file themselves). All integers little-endian; strings and byte arrays have a uint32
// length prefix.

#include "daemon/recorder.h"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/descriptor.pb.h>

#include <array>
#include <cstring>
#include <fstream>
#include <iostream>
#include <map>
#include <stdexcept>

#include "daemon/link_codec.h"
#include "proto/link.pb.h"

namespace panoloc::daemon {
namespace {

constexpr std::array<char, 8> kMagic = {'\x89', 'M', 'C', 'A', 'P', '0', '\r', '\n'};
enum Op : uint8_t {
  kHeader = 0x01,
  kFooter = 0x02,
  kSchema = 0x03,
  kChannel = 0x04,
  kMessage = 0x05,
  kDataEnd = 0x0F,
};

void Put16(std::string* out, uint16_t v) {
  for (int i = 0; i < 2; ++i) out->push_back(static_cast<char>(v >> (8 * i)));
}
void Put32(std::string* out, uint32_t v) {
  for (int i = 0; i < 4; ++i) out->push_back(static_cast<char>(v >> (8 * i)));
}
void Put64(std::string* out, uint64_t v) {
  for (int i = 0; i < 8; ++i) out->push_back(static_cast<char>(v >> (8 * i)));
}
void PutString(std::string* out, const std::string& s) {
  Put32(out, static_cast<uint32_t>(s.size()));
  out->append(s);
}

uint64_t Get(const std::string& s, size_t at, int bytes) {
  uint64_t v = 0;
  for (int i = 0; i < bytes; ++i)
    v |= static_cast<uint64_t>(static_cast<uint8_t>(s[at + i])) << (8 * i);
  return v;
}

uint64_t Nanos(double seconds) {
  return seconds > 0 ? static_cast<uint64_t>(seconds * 1e9 + 0.5) : 0;
}

// The channels, in the order their ids are given (1, 2, ...).
struct ChannelDef {
  const char* topic;
  const google::protobuf::Descriptor* type;
};
const std::vector<ChannelDef>& Channels() {
  static const std::vector<ChannelDef> channels = {
      {"/robot", link::Hello::descriptor()},
      {"/camera", link::Frame::descriptor()},
      {"/cmd/head", link::HeadCommand::descriptor()},
      {"/cmd/body", link::BodyCommand::descriptor()},
      {"/cmd/camera", link::CameraCommand::descriptor()},
      {"/sim/teleport", link::SimTeleport::descriptor()},
  };
  return channels;
}
uint16_t ChannelId(const std::string& topic) {
  const auto& c = Channels();
  for (size_t i = 0; i < c.size(); ++i) {
    if (topic == c[i].topic) return static_cast<uint16_t>(i + 1);
  }
  return 0;
}

class McapWriter {
 public:
  bool Open(const std::string& path, std::string* error) {
    out_.open(path, std::ios::binary | std::ios::trunc);
    if (!out_) {
      *error = "cannot create the recording " + path + ": " + std::strerror(errno);
      return false;
    }
    out_.write(kMagic.data(), kMagic.size());
    std::string header;
    PutString(&header, "");  // profile: none (protobuf messages of our own schemas)
    PutString(&header, "panoloc");
    Record(kHeader, header);
    std::map<const google::protobuf::Descriptor*, uint16_t> schema_ids;
    uint16_t channel_id = 0;
    for (const auto& c : Channels()) {
      uint16_t& schema_id = schema_ids[c.type];
      if (schema_id == 0) {
        schema_id = static_cast<uint16_t>(schema_ids.size());
        google::protobuf::FileDescriptorSet set;
        c.type->file()->CopyTo(set.add_file());
        std::string schema;
        Put16(&schema, schema_id);
        PutString(&schema, c.type->full_name());
        PutString(&schema, "protobuf");
        PutString(&schema, set.SerializeAsString());
        Record(kSchema, schema);
      }
      std::string channel;
      Put16(&channel, ++channel_id);
      Put16(&channel, schema_id);
      PutString(&channel, c.topic);
      PutString(&channel, "protobuf");
      Put32(&channel, 0);  // metadata: empty map
      Record(kChannel, channel);
    }
    return static_cast<bool>(out_);
  }

  void Message(const char* topic, double time_s, const google::protobuf::MessageLite& m) {
    if (!out_) return;
    const uint16_t id = ChannelId(topic);
    std::string record;
    Put16(&record, id);
    Put32(&record, ++sequence_[id]);
    Put64(&record, Nanos(time_s));
    Put64(&record, Nanos(time_s));
    record.append(m.SerializeAsString());
    Record(kMessage, record);
    if (!out_ && !warned_) {
      std::cerr << "panolocd: warning: cannot write the recording any more: "
                << std::strerror(errno) << "\n";
      warned_ = true;
    }
  }

  void Close() {
    if (!out_.is_open()) return;
    std::string data_end;
    Put32(&data_end, 0);  // no CRC
    Record(kDataEnd, data_end);
    std::string footer;
    Put64(&footer, 0);  // no summary section
    Put64(&footer, 0);  // no summary offset section
    Put32(&footer, 0);  // no summary CRC
    Record(kFooter, footer);
    out_.write(kMagic.data(), kMagic.size());
    out_.close();
  }

 private:
  void Record(uint8_t op, const std::string& content) {
    std::string head(1, static_cast<char>(op));
    Put64(&head, content.size());
    out_.write(head.data(), static_cast<std::streamsize>(head.size()));
    out_.write(content.data(), static_cast<std::streamsize>(content.size()));
  }

  std::ofstream out_;
  std::map<uint16_t, uint32_t> sequence_;
  bool warned_ = false;
};

link::Frame ToLinkFrame(const RobotFrame& f, uint64_t sequence, int jpeg_quality,
                        const SimulatorControl* sim) {
  link::Frame out;
  out.set_sequence(sequence);
  out.set_capture_time_s(f.time_s);
  out.set_width(static_cast<uint32_t>(f.image.width));
  out.set_height(static_cast<uint32_t>(f.image.height));
  const auto format = jpeg_quality > 0 ? link::PIXEL_FORMAT_JPEG : link::PIXEL_FORMAT_YCBCR444;
  out.set_pixel_format(format);
  if (std::string e = link::EncodeImage(f.image, format, jpeg_quality, out.mutable_data());
      !e.empty()) {
    out.clear_data();
  }
  *out.mutable_joints() = link::ToLink(f.joints, f.time_s);
  auto* o = out.mutable_odometry();
  o->set_time_s(f.time_s);
  o->set_x_m(f.odometry.x);
  o->set_y_m(f.odometry.y);
  o->set_heading_rad(f.odometry.heading);
  if (sim) {
    const TruePose p = sim->GetTruePose();
    out.mutable_true_pose()->set_x_m(p.x);
    out.mutable_true_pose()->set_y_m(p.y);
    out.mutable_true_pose()->set_heading_rad(p.heading);
  }
  return out;
}

class RecordingRobot : public Robot, public SimulatorControl {
 public:
  RecordingRobot(std::unique_ptr<Robot> robot, const RecordOptions& options)
      : robot_(std::move(robot)), options_(options) {}
  ~RecordingRobot() override { writer_.Close(); }

  bool Open(std::string* error) {
    if (!writer_.Open(options_.path, error)) return false;
    WriteHello();
    return true;
  }

  std::string Describe() const override { return robot_->Describe(); }
  core::CameraIntrinsics intrinsics() const override { return robot_->intrinsics(); }
  double readout_time_s() const override { return robot_->readout_time_s(); }
  double frame_period_s() const override { return robot_->frame_period_s(); }

  RobotFrame NextFrame() override {
    RobotFrame f = robot_->NextFrame();
    // A link robot knows its frame period and readout only once it has said hello.
    if (robot_->frame_period_s() != hello_period_ || robot_->readout_time_s() != hello_readout_) {
      WriteHello(f.time_s);
    }
    last_time_s_ = f.time_s;
    writer_.Message("/camera", f.time_s,
                    ToLinkFrame(f, ++frames_, options_.jpeg_quality, robot_->simulator()));
    return f;
  }
  void SetHead(const HeadCommand& c) override {
    link::HeadCommand m;
    m.set_head_pan(c.pan);
    m.set_head_tilt(c.tilt);
    m.set_neck_tilt(c.neck_tilt);
    writer_.Message("/cmd/head", last_time_s_, m);
    robot_->SetHead(c);
  }
  void SetBody(const BodyCommand& c) override {
    link::BodyCommand m;
    m.set_forward_m_s(c.forward_m_s);
    m.set_turn_rate_rad_s(c.turn_rate_rad_s);
    writer_.Message("/cmd/body", last_time_s_, m);
    robot_->SetBody(c);
  }
  void SetCamera(const CameraSettings& s) override {
    link::CameraCommand m;
    m.set_gain(static_cast<uint32_t>(std::max(0, s.gain)));
    m.set_shutter(static_cast<uint32_t>(std::max(0, s.shutter)));
    writer_.Message("/cmd/camera", last_time_s_, m);
    robot_->SetCamera(s);
  }
  SimulatorControl* simulator() override { return robot_->simulator() ? this : nullptr; }

  TruePose GetTruePose() const override { return robot_->simulator()->GetTruePose(); }
  // The recorded robot's own answer: recording must not let a teleport into a wall through.
  std::string WhyCannotStand(const TruePose& pose) const override {
    return robot_->simulator()->WhyCannotStand(pose);
  }
  void Teleport(const TruePose& pose) override {
    link::SimTeleport m;
    m.mutable_pose()->set_x_m(pose.x);
    m.mutable_pose()->set_y_m(pose.y);
    m.mutable_pose()->set_heading_rad(pose.heading);
    writer_.Message("/sim/teleport", last_time_s_, m);
    robot_->simulator()->Teleport(pose);
  }

 private:
  void WriteHello(double time_s = 0.0) {
    link::Hello h;
    h.set_link_version(link::kLinkVersion);
    h.set_robot_name(robot_->Describe());
    const auto in = robot_->intrinsics();
    auto* c = h.mutable_camera();
    c->set_width(static_cast<uint32_t>(in.width));
    c->set_height(static_cast<uint32_t>(in.height));
    c->set_horizontal_fov_deg(in.horizontal_fov_deg);
    c->set_pixel_format(options_.jpeg_quality > 0 ? link::PIXEL_FORMAT_JPEG
                                                  : link::PIXEL_FORMAT_YCBCR444);
    hello_period_ = robot_->frame_period_s();
    hello_readout_ = robot_->readout_time_s();
    c->set_frame_period_s(hello_period_);
    c->set_readout_time_s(hello_readout_);
    h.set_simulated(robot_->simulator() != nullptr);
    writer_.Message("/robot", time_s, h);
  }

  std::unique_ptr<Robot> robot_;
  RecordOptions options_;
  McapWriter writer_;
  uint64_t frames_ = 0;
  double last_time_s_ = 0.0;
  double hello_period_ = 0.0;
  double hello_readout_ = 0.0;
};

// Reads the records of an MCAP file one by one, without loading it.
class McapReader {
 public:
  bool Open(const std::string& path, std::string* error) {
    path_ = path;
    in_.open(path, std::ios::binary);
    if (!in_) {
      *error = "cannot open the recording " + path + ": " + std::strerror(errno);
      return false;
    }
    std::array<char, 8> magic{};
    in_.read(magic.data(), magic.size());
    if (!in_ || magic != kMagic) {
      *error = path + " is not an MCAP file (bad magic)";
      return false;
    }
    return true;
  }

  // The next Message on a known channel: false at the end (or at a truncated record, which
  // `truncated()` then reports).
  bool Next(uint16_t* channel, double* time_s, std::string* data) {
    while (true) {
      std::array<char, 9> head{};
      in_.read(head.data(), head.size());
      if (in_.gcount() == 0) return false;
      if (in_.gcount() != 9) {
        truncated_ = true;
        return false;
      }
      const auto op = static_cast<uint8_t>(head[0]);
      const uint64_t length = Get(std::string(head.data() + 1, 8), 0, 8);
      if (op == kFooter || op == kDataEnd) {
        if (op == kFooter) return false;
        in_.seekg(static_cast<std::streamoff>(length), std::ios::cur);
        continue;
      }
      if (length > (64u << 20)) {
        truncated_ = true;
        return false;
      }
      std::string content(length, '\0');
      in_.read(content.data(), static_cast<std::streamsize>(length));
      if (static_cast<uint64_t>(in_.gcount()) != length) {
        truncated_ = true;
        return false;
      }
      if (op != kMessage || length < 22) continue;
      *channel = static_cast<uint16_t>(Get(content, 0, 2));
      *time_s = static_cast<double>(Get(content, 6, 8)) * 1e-9;
      data->assign(content, 22, std::string::npos);
      return true;
    }
  }
  bool truncated() const { return truncated_; }
  const std::string& path() const { return path_; }

 private:
  std::string path_;
  std::ifstream in_;
  bool truncated_ = false;
};

class ReplayRobot : public Robot {
 public:
  bool Open(const std::string& path, std::string* error) {
    if (!reader_.Open(path, error)) return false;
    // The description comes first; the first frame tells the rest.
    uint16_t channel = 0;
    double t = 0;
    std::string data;
    while (reader_.Next(&channel, &t, &data)) {
      if (channel == ChannelId("/robot")) {
        if (!hello_.ParseFromString(data)) break;
        have_hello_ = true;
        continue;
      }
      if (channel == ChannelId("/camera")) {
        if (!next_.ParseFromString(data)) {
          *error = path + ": the first frame is malformed";
          return false;
        }
        have_next_ = true;
        break;
      }
    }
    if (!have_hello_ || !have_next_) {
      *error = path + " holds no panoloc recording (no /robot description or no /camera frame)";
      return false;
    }
    intrinsics_.width = static_cast<int>(hello_.camera().width());
    intrinsics_.height = static_cast<int>(hello_.camera().height());
    intrinsics_.horizontal_fov_deg = hello_.camera().horizontal_fov_deg();
    if (std::string e = intrinsics_.Validate(); !e.empty()) {
      *error = path + ": bad camera description: " + e;
      return false;
    }
    return true;
  }

  std::string Describe() const override {
    return "replay:" + reader_.path() + " (" + hello_.robot_name() + ")";
  }
  core::CameraIntrinsics intrinsics() const override { return intrinsics_; }
  double readout_time_s() const override { return hello_.camera().readout_time_s(); }
  double frame_period_s() const override {
    return hello_.camera().frame_period_s() > 0 ? hello_.camera().frame_period_s() : 1.0 / 30;
  }

  RobotFrame NextFrame() override {
    if (!have_next_) {
      throw std::runtime_error("end of the recording " + reader_.path() + " after " +
                               std::to_string(frames_) + " frames" +
                               (reader_.truncated() ? " (the file is truncated)" : ""));
    }
    RobotFrame out;
    if (std::string e =
            link::DecodeImage(next_.pixel_format(), static_cast<int>(next_.width()),
                              static_cast<int>(next_.height()), next_.data(), &out.image);
        !e.empty()) {
      throw std::runtime_error("recording " + reader_.path() + ", frame " +
                               std::to_string(next_.sequence()) + ": " + e);
    }
    out.time_s = next_.capture_time_s();
    out.joints = link::FromLink(next_.joints());
    out.odometry = {next_.odometry().x_m(), next_.odometry().y_m(), next_.odometry().heading_rad()};
    ++frames_;
    // Read ahead to the next frame.
    have_next_ = false;
    uint16_t channel = 0;
    double t = 0;
    std::string data;
    while (reader_.Next(&channel, &t, &data)) {
      if (channel != ChannelId("/camera")) continue;
      have_next_ = next_.ParseFromString(data);
      break;
    }
    return out;
  }
  // Open loop: commands are counted and not obeyed.
  void SetHead(const HeadCommand&) override { Ignored(); }
  void SetBody(const BodyCommand&) override { Ignored(); }
  void SetCamera(const CameraSettings&) override { Ignored(); }

 private:
  void Ignored() {
    if (commands_++ == 0) {
      std::cerr << "panolocd: replay: commands are logged and not obeyed (open loop)\n";
    }
  }

  McapReader reader_;
  link::Hello hello_;
  bool have_hello_ = false;
  link::Frame next_;
  bool have_next_ = false;
  core::CameraIntrinsics intrinsics_;
  uint64_t frames_ = 0;
  uint64_t commands_ = 0;
};

}  // namespace

std::unique_ptr<Robot> MakeRecordingRobot(std::unique_ptr<Robot> robot,
                                          const RecordOptions& options, std::string* error) {
  if (options.jpeg_quality < 0 || options.jpeg_quality > 100) {
    *error = "the recording's JPEG quality must be 1..100 (0: lossless)";
    return nullptr;
  }
  auto r = std::make_unique<RecordingRobot>(std::move(robot), options);
  if (!r->Open(error)) return nullptr;
  return r;
}

std::unique_ptr<Robot> MakeReplayRobot(const std::string& path, std::string* error) {
  auto r = std::make_unique<ReplayRobot>();
  if (!r->Open(path, error)) return nullptr;
  return r;
}

}  // namespace panoloc::daemon
