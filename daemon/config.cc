#include "daemon/config.h"

#include <google/protobuf/io/tokenizer.h>
#include <google/protobuf/text_format.h>

#include <boost/asio/io_context.hpp>
#include <boost/asio/ip/address.hpp>
#include <boost/asio/ip/tcp.hpp>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "daemon/request_checks.h"
#include "proto/config.pb.h"

namespace panoloc::daemon {

namespace {

class Collector : public google::protobuf::io::ErrorCollector {
 public:
  explicit Collector(std::string filename) : filename_(std::move(filename)) {}
  void AddError(int line, int column, const std::string& message) override {
    if (!text_.empty()) text_ += "\n";
    text_ += filename_ + ":" + std::to_string(line + 1) + ":" + std::to_string(column + 1) + ": " +
             message;
  }
  void AddWarning(int line, int column, const std::string& message) override {
    AddError(line, column, "warning: " + message);
  }
  const std::string& text() const { return text_; }

 private:
  std::string filename_;
  std::string text_;
};

// The field's value as a number (numeric fields only).
double NumberValue(const google::protobuf::Message& m, const google::protobuf::FieldDescriptor* f) {
  const auto* r = m.GetReflection();
  using FD = google::protobuf::FieldDescriptor;
  switch (f->cpp_type()) {
    case FD::CPPTYPE_INT32:
      return r->GetInt32(m, f);
    case FD::CPPTYPE_UINT32:
      return r->GetUInt32(m, f);
    case FD::CPPTYPE_INT64:
      return static_cast<double>(r->GetInt64(m, f));
    case FD::CPPTYPE_UINT64:
      return static_cast<double>(r->GetUInt64(m, f));
    case FD::CPPTYPE_DOUBLE:
      return r->GetDouble(m, f);
    case FD::CPPTYPE_FLOAT:
      return r->GetFloat(m, f);
    default:
      return 0.0;
  }
}

std::string FormatNumber(double v) {
  std::ostringstream s;
  s << v;
  return s.str();
}

}  // namespace

std::string CheckValue(const google::protobuf::Message& message,
                       const google::protobuf::FieldDescriptor* field, const std::string& path) {
  using FD = google::protobuf::FieldDescriptor;
  if (field->cpp_type() == FD::CPPTYPE_BOOL) return {};
  const std::string rule = field->options().GetExtension(proto::valid);
  if (rule.empty()) return path + " has no validity rule in proto/config.proto";
  if (rule == "any") {
    if (field->cpp_type() == FD::CPPTYPE_DOUBLE || field->cpp_type() == FD::CPPTYPE_FLOAT) {
      const double v = NumberValue(message, field);
      if (!std::isfinite(v)) return path + " must be finite, got " + FormatNumber(v);
    }
    return {};
  }
  if (field->cpp_type() == FD::CPPTYPE_STRING) {
    const std::string value = message.GetReflection()->GetString(message, field);
    std::string choices;
    std::istringstream in(rule);
    for (std::string choice; std::getline(in, choice, '|');) {
      if (choice == value) return {};
      choices += (choices.empty() ? "\"" : ", \"") + choice + "\"";
    }
    return path + " must be one of " + choices + ", got \"" + value + "\"";
  }
  const double v = NumberValue(message, field);
  std::istringstream in(rule);
  if (rule[0] == '>') {
    const bool inclusive = rule.size() > 1 && rule[1] == '=';
    in.ignore(inclusive ? 2 : 1);
    double a = 0.0;
    in >> a;
    if (!in) return path + " has a bad validity rule '" + rule + "'";
    const bool ok = std::isfinite(v) && (inclusive ? v >= a : v > a);
    if (!ok) return path + " must be " + rule + ", got " + FormatNumber(v);
    return {};
  }
  char open = 0, comma = 0, close = 0;
  double a = 0.0, b = 0.0;
  in >> open >> a >> comma >> b >> close;
  if (!in || (open != '[' && open != '(') || comma != ',' || (close != ']' && close != ')')) {
    return path + " has a bad validity rule '" + rule + "'";
  }
  const bool ok =
      std::isfinite(v) && (open == '[' ? v >= a : v > a) && (close == ']' ? v <= b : v < b);
  if (!ok) return path + " must be in " + rule + ", got " + FormatNumber(v);
  return {};
}

std::string CheckFields(const google::protobuf::Message& message, const std::string& prefix) {
  const auto* d = message.GetDescriptor();
  const auto* r = message.GetReflection();
  for (int i = 0; i < d->field_count(); ++i) {
    const auto* f = d->field(i);
    if (f->is_repeated() || !r->HasField(message, f)) continue;
    const std::string path = prefix.empty() ? f->name() : prefix + "." + f->name();
    if (f->cpp_type() == google::protobuf::FieldDescriptor::CPPTYPE_MESSAGE) {
      if (std::string e = CheckFields(r->GetMessage(message, f), path); !e.empty()) return e;
      continue;
    }
    if (std::string e = CheckValue(message, f, path); !e.empty()) return e;
  }
  return {};
}

namespace {

#define PANOLOC_SET(msg, field, target) \
  if ((msg).has_##field()) (target) = (msg).field()

}  // namespace

std::string ParseListenAddress(const std::string& text, std::string* address, uint16_t* port) {
  std::string host, port_text;
  if (!text.empty() && text[0] == '[') {
    const auto close = text.find(']');
    if (close == std::string::npos || close + 1 >= text.size() || text[close + 1] != ':') {
      return "bad listen address '" + text + "': expected [IPV6]:PORT";
    }
    host = text.substr(1, close - 1);
    port_text = text.substr(close + 2);
  } else {
    const auto colon = text.rfind(':');
    if (colon == std::string::npos) return "bad listen address '" + text + "': expected ADDR:PORT";
    host = text.substr(0, colon);
    port_text = text.substr(colon + 1);
  }
  if (host.empty()) return "bad listen address '" + text + "': the address is empty";
  if (port_text.empty() || port_text.size() > 5 ||
      port_text.find_first_not_of("0123456789") != std::string::npos ||
      std::stoul(port_text) > 65535) {
    return "bad listen address '" + text + "': the port must be a number in 0..65535";
  }
  *address = host;
  *port = static_cast<uint16_t>(std::stoul(port_text));
  return {};
}

bool IsLoopbackAddress(const std::string& address) {
  boost::system::error_code ec;
  const auto a = boost::asio::ip::make_address(address, ec);
  if (!ec) return a.is_loopback();
  // A name (even "localhost") is loopback only when everything it resolves to is: /etc/hosts
  // may say otherwise.
  boost::asio::io_context io;
  boost::asio::ip::tcp::resolver resolver(io);
  const auto results = resolver.resolve(address, "", ec);
  if (ec || results.empty()) return false;
  for (const auto& r : results) {
    if (!r.endpoint().address().is_loopback()) return false;
  }
  return true;
}

std::string ApplyConfigText(const std::string& text, const std::string& filename,
                            DaemonSettings* s) {
  proto::DaemonConfig config;
  google::protobuf::TextFormat::Parser parser;
  Collector errors(filename);
  parser.RecordErrorsTo(&errors);
  if (!parser.ParseFromString(text, &config)) {
    return errors.text().empty() ? filename + ": cannot parse" : errors.text();
  }
  const std::string where = filename + ": ";
  // Every field set is checked against its rule in proto/config.proto, named by its path.
  if (std::string e = CheckFields(config, ""); !e.empty()) return where + e;
  if (std::string e = CheckValueRanges(config); !e.empty()) return where + e;
  if (config.has_listen()) {
    if (auto e = ParseListenAddress(config.listen(), &s->server.address, &s->server.port);
        !e.empty()) {
      return where + "listen: " + e;
    }
  }
  PANOLOC_SET(config, robot, s->robot);
  PANOLOC_SET(config, realtime, s->engine.realtime);
  PANOLOC_SET(config, require_token, s->server.require_token);
  PANOLOC_SET(config, idle_time_factor, s->engine.idle_time_factor);
  PANOLOC_SET(config, lockstep, s->engine.lockstep);

  const auto& c = config.calibration();
  auto& ec = s->engine.calibration;
  PANOLOC_SET(c, settle_frames, ec.procedure.settle_frames);
  PANOLOC_SET(c, sweep_frames, ec.procedure.sweep_frames);
  PANOLOC_SET(c, head_pan_limit_deg, ec.procedure.sweep_pan_limit_deg);
  PANOLOC_SET(c, body_turn_rate_deg_s, ec.body_turn_rate_deg_s);
  PANOLOC_SET(c, pixel_stride, ec.procedure.pixel_stride);
  PANOLOC_SET(c, em_max_iterations, ec.procedure.clustering.max_iterations);
  PANOLOC_SET(c, em_max_samples, ec.procedure.clustering.max_samples);
  PANOLOC_SET(c, em_seed, ec.procedure.clustering.seed);
  if (c.has_illumination()) {
    // The field's rule has admitted the name.
    ec.illumination = *core::ParseIlluminationMode(c.illumination());
  }

  const auto& l = config.learning();
  auto& el = s->engine.learning;
  PANOLOC_SET(l, min_views_per_sector, el.scan.min_views_per_sector);
  PANOLOC_SET(l, min_body_turn_deg, el.scan.min_body_turn_deg);
  PANOLOC_SET(l, head_pan_limit_deg, el.scan.head_pan_limit_deg);
  PANOLOC_SET(l, head_tilt_deg, el.scan.head_tilt_deg);
  PANOLOC_SET(l, body_turn_rate_deg_s, el.scan.body_turn_rate_deg_s);
  PANOLOC_SET(l, max_duration_s, el.scan.max_duration_s);
  PANOLOC_SET(l, self_check_frames, el.self_check_frames);
  PANOLOC_SET(l, drift_correction, el.drift_correction);
  PANOLOC_SET(l, unseen_turn_check, el.unseen_turn_check);
  PANOLOC_SET(l, reference_min_updates, el.reference_min_updates);
  PANOLOC_SET(l, reference_max_std_deg, el.reference_max_std_deg);
  PANOLOC_SET(l, place_check_min_distance_m, el.place_check.min_distance_m);
  PANOLOC_SET(l, place_check_min_agreement, el.place_check.min_agreement);

  const auto& z = config.localization();
  auto& ez = s->engine.localization;
  PANOLOC_SET(z, head_sweep_limit_deg, ez.head_sweep_limit_deg);
  PANOLOC_SET(z, head_tilt_deg, ez.head_tilt_deg);
  PANOLOC_SET(z, memorize_frames, ez.memorize_frames);
  PANOLOC_SET(z, position_method, ez.position_method);
  PANOLOC_SET(z, smoothing, ez.localizer.multi_spot.smoothing);
  if (z.has_normalization()) {
    if (z.normalization() == "none") {
      ez.localizer.multi_spot.normalization = core::ConfidenceNormalization::kNone;
    } else if (z.normalization() == "by_self") {
      ez.localizer.multi_spot.normalization = core::ConfidenceNormalization::kBySelf;
    } else {
      return where + "localization.normalization must be \"none\" or \"by_self\", got \"" +
             z.normalization() + "\"";
    }
  }
  PANOLOC_SET(z, match_all_spots, ez.localizer.match_all_spots);
  PANOLOC_SET(z, log_floor_probability, ez.localizer.alignment.log_floor_probability);
  PANOLOC_SET(z, noise_min_separation_sectors, ez.localizer.alignment.noise_min_separation_sectors);
  PANOLOC_SET(z, scanline_spacing_px, ez.features.scanline_spacing_px);
  PANOLOC_SET(z, sample_step_px, ez.features.sample_step_px);
  PANOLOC_SET(z, max_elevation_deg, ez.features.max_elevation_deg);
  PANOLOC_SET(z, heading_filter, ez.heading_filter);
  PANOLOC_SET(z, memorize_turn_rate_deg_s, ez.memorize_turn_rate_deg_s);
  PANOLOC_SET(z, bearing, ez.bearing);
  PANOLOC_SET(z, ambiguous_frame_weight, ez.ambiguous_frame_weight);
  const auto& mc = z.mcl();
  PANOLOC_SET(mc, num_particles, ez.mcl.mcl.num_particles);
  PANOLOC_SET(mc, seed, ez.mcl.mcl.seed);
  PANOLOC_SET(mc, bounds_margin_m, ez.mcl.bounds_margin_m);
  PANOLOC_SET(mc, alpha_slow, ez.mcl.mcl.alpha_slow);
  PANOLOC_SET(mc, alpha_fast, ez.mcl.mcl.alpha_fast);
  PANOLOC_SET(mc, bearing_temperature, ez.mcl.mcl.bearing.temperature);
  PANOLOC_SET(mc, heading_outlier_weight, ez.mcl.mcl.heading_outlier_weight);
  PANOLOC_SET(mc, update_every_frames, ez.mcl.update_every_frames);
  PANOLOC_SET(mc, parallax, ez.mcl.parallax);
  PANOLOC_SET(mc, parallax_temperature, ez.mcl.mcl.parallax_temperature);
  PANOLOC_SET(mc, max_random_fraction, ez.mcl.mcl.max_random_fraction);
  PANOLOC_SET(mc, refine_spot_frames, ez.mcl.refine_spot_frames);
  PANOLOC_SET(mc, model_install_frames, ez.mcl.model_install_frames);
  PANOLOC_SET(mc, refine_whole_max_spots, ez.mcl.refine_whole_max_spots);
  PANOLOC_SET(mc, parallax_scale, ez.mcl.parallax_scale);
  PANOLOC_SET(mc, camera_offset, ez.mcl.camera_offset);
  PANOLOC_SET(mc, parallax_confidence_above_spread_m,
              ez.mcl.mcl.parallax_confidence_above_spread_m);

  const auto& g = config.go_to();
  auto& eg = s->engine.go_to;
  PANOLOC_SET(g, arrival_radius_m, eg.controller.arrival_radius_m);
  PANOLOC_SET(g, progress_min_m, eg.controller.progress_min_m);
  PANOLOC_SET(g, mcl_arrival_radius_m, eg.mcl_controller.arrival_radius_m);
  PANOLOC_SET(g, mcl_progress_min_m, eg.mcl_controller.progress_min_m);
  // The rest of the controller is the same for both methods.
  for (core::GotoOptions* o : {&eg.controller, &eg.mcl_controller}) {
    PANOLOC_SET(g, arrival_updates, o->arrival_updates);
    PANOLOC_SET(g, max_forward_speed_m_s, o->max_forward_speed_m_s);
    PANOLOC_SET(g, max_turn_rate_rad_s, o->max_turn_rate_rad_s);
    PANOLOC_SET(g, heading_gain, o->heading_gain);
    PANOLOC_SET(g, distance_gain, o->distance_gain);
    PANOLOC_SET(g, turn_in_place_deg, o->turn_in_place_deg);
    PANOLOC_SET(g, progress_window_s, o->progress_window_s);
    PANOLOC_SET(g, timeout_s, o->timeout_s);
  }
  PANOLOC_SET(g, mcl_settle_std_m, eg.mcl_settle_std_m);
  PANOLOC_SET(g, settle_max_s, eg.settle_max_s);
  PANOLOC_SET(g, final_steps, eg.final_approach.max_steps);
  PANOLOC_SET(g, final_look_s, eg.final_approach.look_s);
  PANOLOC_SET(g, final_tolerance_m, eg.final_approach.tolerance_m);
  PANOLOC_SET(g, final_no_progress_m, eg.final_no_progress_m);
  PANOLOC_SET(g, final_handover_s, eg.final_handover_s);
  PANOLOC_SET(g, no_estimate_timeout_s, eg.no_estimate_timeout_s);
  PANOLOC_SET(g, progress_interval_s, eg.progress_interval_s);
  PANOLOC_SET(g, settle_s, eg.settle_s);
  PANOLOC_SET(g, update_interval_s, eg.update_interval_s);

  const auto& v = config.server();
  auto& sv = s->server;
  PANOLOC_SET(v, max_queued_events, sv.max_queued_events);
  PANOLOC_SET(v, max_sessions, sv.max_sessions);
  PANOLOC_SET(v, max_in_flight, sv.max_in_flight);
  if (v.has_handshake_timeout_ms()) {
    sv.handshake_timeout = std::chrono::milliseconds(v.handshake_timeout_ms());
  }

  const auto& m = config.sim();
  PANOLOC_SET(m, seed, s->sim.seed);
  if (m.has_start_x_m() || m.has_start_y_m() || m.has_start_heading_deg()) {
    s->sim.has_start = true;
    s->sim.start_x = m.start_x_m();
    s->sim.start_y = m.start_y_m();
    s->sim.start_heading_deg = m.start_heading_deg();
  }

  if (std::string e = s->engine.Validate(); !e.empty()) return where + e;
  // The token is filled in later; check the rest of the server options without it.
  ServerOptions check = s->server;
  check.require_token = false;
  if (std::string e = check.Validate(); !e.empty()) return where + e;
  return {};
}

std::string LoadConfigFile(const std::string& path, DaemonSettings* settings) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) {
    return "config file '" + path + "' is not a regular file";
  }
  if (std::filesystem::file_size(path, ec) > (1u << 20)) {
    return "config file '" + path + "' is larger than 1 MiB";
  }
  std::ifstream in(path);
  if (!in) return "cannot read config file '" + path + "'";
  std::ostringstream text;
  text << in.rdbuf();
  return ApplyConfigText(text.str(), path, settings);
}

}  // namespace panoloc::daemon
