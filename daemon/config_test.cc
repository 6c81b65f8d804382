#include "daemon/config.h"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/text_format.h>
#include <gtest/gtest.h>

#include <fstream>
#include <memory>
#include <sstream>

#include "daemon/presets.h"
#include "proto/config.pb.h"

namespace panoloc::daemon {
namespace {

TEST(ConfigTest, DefaultsAreValid) {
  DaemonSettings s;
  EXPECT_EQ(s.engine.Validate(), "");
  EXPECT_EQ(ApplyConfigText("", "empty.conf", &s), "");
}

TEST(ConfigTest, AppliesFieldsAndKeepsTheOthers) {
  DaemonSettings s;
  const double turn = s.engine.learning.scan.body_turn_rate_deg_s;
  ASSERT_EQ(ApplyConfigText(R"(
      listen: "0.0.0.0:9000"
      learning { min_views_per_sector: 3 }
      localization { normalization: "by_self" smoothing: 0.1 }
      go_to { arrival_radius_m: 0.2 }
      sim { start_x_m: 1 start_y_m: 2 }
    )",
                            "a.conf", &s),
            "");
  EXPECT_EQ(s.server.address, "0.0.0.0");
  EXPECT_EQ(s.server.port, 9000);
  EXPECT_EQ(s.engine.learning.scan.min_views_per_sector, 3);
  EXPECT_EQ(s.engine.learning.scan.body_turn_rate_deg_s, turn);
  EXPECT_EQ(s.engine.localization.localizer.multi_spot.normalization,
            core::ConfidenceNormalization::kBySelf);
  EXPECT_DOUBLE_EQ(s.engine.localization.localizer.multi_spot.smoothing, 0.1);
  EXPECT_DOUBLE_EQ(s.engine.go_to.controller.arrival_radius_m, 0.2);
  EXPECT_TRUE(s.sim.has_start);
  EXPECT_DOUBLE_EQ(s.sim.start_y, 2.0);
}

TEST(ConfigTest, UnknownFieldIsAnErrorNamingFileLineAndField) {
  DaemonSettings s;
  const std::string err = ApplyConfigText("\nlearning { min_views: 3 }\n", "b.conf", &s);
  EXPECT_NE(err.find("b.conf:2"), std::string::npos) << err;
  EXPECT_NE(err.find("min_views"), std::string::npos) << err;
}

TEST(ConfigTest, BadValuesNameTheField) {
  DaemonSettings s;
  std::string err = ApplyConfigText("go_to { arrival_radius_m: -1 }", "c.conf", &s);
  EXPECT_NE(err.find("arrival_radius_m"), std::string::npos) << err;
  s = DaemonSettings();
  err = ApplyConfigText("localization { normalization: \"sideways\" }", "c.conf", &s);
  EXPECT_NE(err.find("normalization"), std::string::npos) << err;
  s = DaemonSettings();
  err = ApplyConfigText("localization { position_method: \"magic\" }", "c.conf", &s);
  EXPECT_NE(err.find("position_method"), std::string::npos) << err;
  s = DaemonSettings();
  err = ApplyConfigText("listen: \"nowhere\"", "c.conf", &s);
  EXPECT_NE(err.find("listen"), std::string::npos) << err;
  s = DaemonSettings();
  err = ApplyConfigText("calibration { sweep_frames: 0 }", "c.conf", &s);
  EXPECT_NE(err.find("sweep_frames"), std::string::npos) << err;
  s = DaemonSettings();
  err = ApplyConfigText("go_to { final_steps: -1 }", "c.conf", &s);
  EXPECT_NE(err.find("go_to.final_steps"), std::string::npos) << err;
  s = DaemonSettings();
  err = ApplyConfigText("go_to { final_look_s: 0 }", "c.conf", &s);
  EXPECT_NE(err.find("go_to.final_look_s"), std::string::npos) << err;
  s = DaemonSettings();
  err = ApplyConfigText("go_to { final_handover_s: 0 }", "c.conf", &s);
  EXPECT_NE(err.find("go_to.final_handover_s must be > 0"), std::string::npos) << err;
}

// The error names the key as written in the file, generated from the field's rule.
TEST(ConfigTest, ErrorsNameTheKeysPathAndItsRule) {
  DaemonSettings s;
  EXPECT_EQ(ApplyConfigText("go_to { arrival_radius_m: -1 }", "c.conf", &s),
            "c.conf: go_to.arrival_radius_m must be > 0, got -1");
  EXPECT_EQ(ApplyConfigText("calibration { head_pan_limit_deg: 500 }", "c.conf", &s),
            "c.conf: calibration.head_pan_limit_deg must be in [0, 90], got 500");
  EXPECT_EQ(ApplyConfigText("localization { mcl { alpha_fast: 0 } }", "c.conf", &s),
            "c.conf: localization.mcl.alpha_fast must be in (0, 1], got 0");
  EXPECT_EQ(ApplyConfigText("learning { reference_max_std_deg: 0 }", "c.conf", &s),
            "c.conf: learning.reference_max_std_deg must be in (0, 180], got 0");
  EXPECT_EQ(ApplyConfigText("sim { start_x_m: inf }", "c.conf", &s),
            "c.conf: sim.start_x_m must be finite, got inf");
  EXPECT_EQ(ApplyConfigText("localization { normalization: \"sideways\" }", "c.conf", &s),
            "c.conf: localization.normalization must be one of \"none\", \"by_self\", got "
            "\"sideways\"");
}

// Every field of the schema but the switches carries a rule, and every rule parses.
void CheckEveryRule(const google::protobuf::Descriptor* d, const std::string& prefix) {
  using FD = google::protobuf::FieldDescriptor;
  for (int i = 0; i < d->field_count(); ++i) {
    const FD* f = d->field(i);
    const std::string path = prefix + f->name();
    if (f->cpp_type() == FD::CPPTYPE_MESSAGE) {
      CheckEveryRule(f->message_type(), path + ".");
      continue;
    }
    if (f->cpp_type() == FD::CPPTYPE_BOOL) continue;
    EXPECT_FALSE(f->options().GetExtension(proto::valid).empty()) << path << " has no rule";
    // A message with the field at a default value: the rule must parse (its verdict may be
    // either).
    std::unique_ptr<google::protobuf::Message> m(
        google::protobuf::MessageFactory::generated_factory()->GetPrototype(d)->New());
    const auto* r = m->GetReflection();
    switch (f->cpp_type()) {
      case FD::CPPTYPE_INT32:
        r->SetInt32(m.get(), f, 1);
        break;
      case FD::CPPTYPE_UINT32:
        r->SetUInt32(m.get(), f, 1);
        break;
      case FD::CPPTYPE_DOUBLE:
        r->SetDouble(m.get(), f, 1.0);
        break;
      case FD::CPPTYPE_STRING:
        r->SetString(m.get(), f, "x");
        break;
      default:
        ADD_FAILURE() << path << ": a field type the check does not know";
    }
    EXPECT_EQ(CheckValue(*m, f, path).find("bad validity rule"), std::string::npos)
        << CheckValue(*m, f, path);
  }
}

TEST(ConfigTest, EveryFieldHasAValidityRule) {
  CheckEveryRule(proto::DaemonConfig::descriptor(), "");
}

TEST(ConfigTest, IlluminationModeIsCheckedAndSet) {
  DaemonSettings s;
  EXPECT_EQ(s.engine.calibration.illumination, core::IlluminationOptions::Mode::kOff);
  EXPECT_EQ(ApplyConfigText("calibration { illumination: \"frame\" }", "x.conf", &s), "");
  EXPECT_EQ(s.engine.calibration.illumination, core::IlluminationOptions::Mode::kFrame);
  const std::string e = ApplyConfigText("calibration { illumination: \"auto\" }", "x.conf", &s);
  EXPECT_NE(e.find("calibration.illumination"), std::string::npos) << e;
  EXPECT_EQ(s.engine.calibration.illumination, core::IlluminationOptions::Mode::kFrame);
}

TEST(ConfigTest, ListenAddresses) {
  std::string a;
  uint16_t p = 0;
  EXPECT_EQ(ParseListenAddress("127.0.0.1:0", &a, &p), "");
  EXPECT_EQ(p, 0);
  EXPECT_EQ(ParseListenAddress("[::1]:7878", &a, &p), "");
  EXPECT_EQ(a, "::1");
  EXPECT_EQ(p, 7878);
  EXPECT_NE(ParseListenAddress("127.0.0.1", &a, &p), "");
  EXPECT_NE(ParseListenAddress("127.0.0.1:70000", &a, &p), "");
  EXPECT_NE(ParseListenAddress(":80", &a, &p), "");
  EXPECT_NE(ParseListenAddress("host:8x", &a, &p), "");
  EXPECT_TRUE(IsLoopbackAddress("127.0.0.1"));
  EXPECT_TRUE(IsLoopbackAddress("127.1.2.3"));
  EXPECT_TRUE(IsLoopbackAddress("::1"));
  EXPECT_TRUE(IsLoopbackAddress("localhost"));
  EXPECT_FALSE(IsLoopbackAddress("0.0.0.0"));
  EXPECT_FALSE(IsLoopbackAddress("192.168.1.5"));
}

TEST(ConfigTest, RobotSpecs) {
  SimRobotOptions o;
  EXPECT_EQ(ParseRobotSpec("sim", &o), "");
  EXPECT_EQ(ParseRobotSpec("sim:tiny", &o), "");
  EXPECT_EQ(o.world, "tiny");
  EXPECT_NE(ParseRobotSpec("sim:", &o), "");
  EXPECT_NE(ParseRobotSpec("aibo:10.0.0.2", &o), "");
}

TEST(ConfigTest, PositionMethodIsMclByDefaultAndThePapersIsSelectable) {
  DaemonSettings s;
  EXPECT_EQ(s.engine.localization.position_method, "mcl");
  EXPECT_TRUE(s.engine.learning.drift_correction);
  EXPECT_TRUE(s.engine.learning.unseen_turn_check);
  ASSERT_EQ(ApplyConfigText(R"(localization { position_method: "multi_spot" } )", "p.conf", &s),
            "");
  EXPECT_EQ(s.engine.localization.position_method, "multi_spot");
  ASSERT_EQ(ApplyConfigText(R"(localization { position_method: "mcl"
                                              mcl { num_particles: 50 seed: 7 } }
                               go_to { mcl_arrival_radius_m: 0.1 max_forward_speed_m_s: 0.1 })",
                            "m.conf", &s),
            "");
  EXPECT_EQ(s.engine.localization.position_method, "mcl");
  EXPECT_EQ(s.engine.localization.mcl.mcl.num_particles, 50);
  EXPECT_EQ(s.engine.localization.mcl.mcl.seed, 7u);
  EXPECT_DOUBLE_EQ(s.engine.go_to.mcl_controller.arrival_radius_m, 0.1);
  // Shared controller fields apply to both methods' controllers.
  EXPECT_DOUBLE_EQ(s.engine.go_to.mcl_controller.max_forward_speed_m_s, 0.1);
  EXPECT_DOUBLE_EQ(s.engine.go_to.controller.max_forward_speed_m_s, 0.1);
}

// Every preset applies cleanly and validates; "best" is the defaults; "paper" is the published
// method; an unknown name is an error listing the presets.
TEST(ConfigTest, PresetsAreConfigurationsOnTopOfTheDefaults) {
  ASSERT_EQ(Presets().front().name, "best");
  for (const Preset& p : Presets()) {
    DaemonSettings s;
    EXPECT_EQ(ApplyPreset(p.name, &s), "") << p.name;
    EXPECT_EQ(s.engine.Validate(), "") << p.name;
    EXPECT_FALSE(p.summary.empty()) << p.name;
  }
  DaemonSettings best;
  ASSERT_EQ(ApplyPreset("best", &best), "");
  EXPECT_EQ(best.engine.localization.position_method, "mcl");
  EXPECT_TRUE(best.engine.localization.heading_filter);
  DaemonSettings paper;
  ASSERT_EQ(ApplyPreset("paper", &paper), "");
  EXPECT_EQ(paper.engine.localization.position_method, "multi_spot");
  EXPECT_FALSE(paper.engine.localization.localizer.match_all_spots);
  EXPECT_DOUBLE_EQ(paper.engine.localization.localizer.multi_spot.smoothing, 0.2);
  EXPECT_FALSE(paper.engine.localization.heading_filter);
  EXPECT_FALSE(paper.engine.learning.drift_correction);
  EXPECT_FALSE(paper.engine.learning.unseen_turn_check);
  EXPECT_DOUBLE_EQ(paper.engine.go_to.controller.arrival_radius_m, 0.12);
  DaemonSettings s;
  EXPECT_EQ(ApplyPreset("fast", &s), "unknown preset 'fast' (presets: best, paper)");
}

TEST(ConfigTest, BearingMethodIsRigidByDefaultAndWarpIsSelectable) {
  DaemonSettings s;
  EXPECT_EQ(s.engine.localization.bearing, "rigid");
  ASSERT_EQ(ApplyConfigText(R"(localization { bearing: "warp" ambiguous_frame_weight: 0.5 })",
                            "b.conf", &s),
            "");
  EXPECT_EQ(s.engine.localization.bearing, "warp");
  EXPECT_DOUBLE_EQ(s.engine.localization.ambiguous_frame_weight, 0.5);
  DaemonSettings t;
  std::string err = ApplyConfigText("localization { bearing: \"bent\" }\n", "b.conf", &t);
  EXPECT_NE(err.find("b.conf: localization.bearing must be one of \"rigid\", \"warp\""),
            std::string::npos)
      << err;
  EXPECT_NE(err.find("bent"), std::string::npos) << err;
  err = ApplyConfigText("localization { ambiguous_frame_weight: 1.5 }\n", "b.conf", &t);
  EXPECT_NE(err.find("localization.ambiguous_frame_weight must be in [0, 1], got 1.5"),
            std::string::npos)
      << err;
}

TEST(ConfigTest, WrongPositionMethodNamesTheFieldAndTheAllowedValues) {
  DaemonSettings s;
  const std::string err =
      ApplyConfigText("localization { position_method: \"kalman\" }\n", "p.conf", &s);
  EXPECT_NE(err.find("p.conf"), std::string::npos) << err;
  EXPECT_NE(err.find("localization.position_method"), std::string::npos) << err;
  EXPECT_NE(err.find("\"mcl\""), std::string::npos) << err;
  EXPECT_NE(err.find("\"multi_spot\""), std::string::npos) << err;
  EXPECT_NE(err.find("kalman"), std::string::npos) << err;
  DaemonSettings t;
  EXPECT_NE(ApplyConfigText("localization { mcl { num_particles: 3 } }", "q.conf", &t)
                .find("num_particles"),
            std::string::npos);
}

// Every field of `message` that `set` does not have, as "path.field".
void MissingFields(const google::protobuf::Message& set, const std::string& prefix,
                   std::vector<std::string>* missing) {
  const auto* d = set.GetDescriptor();
  const auto* r = set.GetReflection();
  for (int i = 0; i < d->field_count(); ++i) {
    const auto* f = d->field(i);
    const std::string name = prefix + f->name();
    if (f->cpp_type() == google::protobuf::FieldDescriptor::CPPTYPE_MESSAGE) {
      MissingFields(r->GetMessage(set, f), name + ".", missing);
    } else if (!r->HasField(set, f)) {
      missing->push_back(name);
    }
  }
}

TEST(ConfigTest, TheExampleConfigParsesSetsEveryFieldAndKeepsTheDefaults) {
  std::ifstream in(PANOLOC_SOURCE_DIR "/deploy/panolocd.conf");
  ASSERT_TRUE(in) << "cannot read deploy/panolocd.conf";
  std::stringstream text;
  text << in.rdbuf();
  // It is a valid configuration ...
  DaemonSettings s;
  ASSERT_EQ(ApplyConfigText(text.str(), "deploy/panolocd.conf", &s), "");
  // ... that names every field of the schema (except the sim start pose, which is commented
  // out because setting it changes the start) ...
  proto::DaemonConfig config;
  ASSERT_TRUE(google::protobuf::TextFormat::ParseFromString(text.str(), &config));
  std::vector<std::string> missing;
  MissingFields(config, "", &missing);
  std::vector<std::string> expected = {"sim.start_x_m", "sim.start_y_m", "sim.start_heading_deg"};
  EXPECT_EQ(missing, expected);
  // ... with the defaults' values.
  const DaemonSettings d;
  EXPECT_EQ(s.server.address, "127.0.0.1");
  EXPECT_EQ(s.server.port, 7878);
  EXPECT_FALSE(s.server.require_token);
  EXPECT_EQ(s.robot, d.robot);
  EXPECT_EQ(s.engine.localization.position_method, d.engine.localization.position_method);
  EXPECT_EQ(s.engine.localization.bearing, d.engine.localization.bearing);
  EXPECT_DOUBLE_EQ(s.engine.localization.ambiguous_frame_weight,
                   d.engine.localization.ambiguous_frame_weight);
  const auto& a = s.engine;
  const auto& b = d.engine;
  EXPECT_EQ(a.calibration.procedure.sweep_frames, b.calibration.procedure.sweep_frames);
  EXPECT_EQ(a.calibration.procedure.pixel_stride, b.calibration.procedure.pixel_stride);
  EXPECT_EQ(a.learning.scan.min_views_per_sector, b.learning.scan.min_views_per_sector);
  EXPECT_DOUBLE_EQ(a.learning.scan.max_duration_s, b.learning.scan.max_duration_s);
  EXPECT_EQ(a.learning.self_check_frames, b.learning.self_check_frames);
  EXPECT_EQ(a.learning.drift_correction, b.learning.drift_correction);
  EXPECT_EQ(a.learning.unseen_turn_check, b.learning.unseen_turn_check);
  EXPECT_DOUBLE_EQ(a.localization.localizer.multi_spot.smoothing,
                   b.localization.localizer.multi_spot.smoothing);
  EXPECT_EQ(a.localization.mcl.mcl.num_particles, b.localization.mcl.mcl.num_particles);
  EXPECT_DOUBLE_EQ(a.localization.mcl.bounds_margin_m, b.localization.mcl.bounds_margin_m);
  EXPECT_EQ(a.localization.mcl.update_every_frames, b.localization.mcl.update_every_frames);
  EXPECT_DOUBLE_EQ(a.localization.mcl.mcl.alpha_fast, b.localization.mcl.mcl.alpha_fast);
  EXPECT_EQ(a.localization.mcl.parallax, b.localization.mcl.parallax);
  EXPECT_EQ(a.localization.mcl.parallax_scale, b.localization.mcl.parallax_scale);
  EXPECT_EQ(a.localization.mcl.camera_offset, b.localization.mcl.camera_offset);
  EXPECT_DOUBLE_EQ(a.localization.mcl.mcl.parallax_confidence_above_spread_m,
                   b.localization.mcl.mcl.parallax_confidence_above_spread_m);
  EXPECT_DOUBLE_EQ(a.localization.mcl.mcl.parallax_temperature,
                   b.localization.mcl.mcl.parallax_temperature);
  EXPECT_DOUBLE_EQ(a.localization.mcl.mcl.bearing.temperature,
                   b.localization.mcl.mcl.bearing.temperature);
  EXPECT_DOUBLE_EQ(a.localization.mcl.mcl.max_random_fraction,
                   b.localization.mcl.mcl.max_random_fraction);
  EXPECT_EQ(a.localization.mcl.refine_spot_frames, b.localization.mcl.refine_spot_frames);
  EXPECT_EQ(a.localization.mcl.refine_whole_max_spots, b.localization.mcl.refine_whole_max_spots);
  EXPECT_EQ(a.localization.mcl.model_install_frames, b.localization.mcl.model_install_frames);
  EXPECT_DOUBLE_EQ(a.localization.memorize_turn_rate_deg_s,
                   b.localization.memorize_turn_rate_deg_s);
  EXPECT_DOUBLE_EQ(a.go_to.controller.arrival_radius_m, b.go_to.controller.arrival_radius_m);
  EXPECT_DOUBLE_EQ(a.go_to.controller.progress_min_m, b.go_to.controller.progress_min_m);
  EXPECT_DOUBLE_EQ(a.go_to.mcl_controller.arrival_radius_m,
                   b.go_to.mcl_controller.arrival_radius_m);
  EXPECT_DOUBLE_EQ(a.go_to.mcl_controller.progress_min_m, b.go_to.mcl_controller.progress_min_m);
  EXPECT_DOUBLE_EQ(a.go_to.mcl_settle_std_m, b.go_to.mcl_settle_std_m);
  EXPECT_EQ(a.go_to.final_approach.max_steps, b.go_to.final_approach.max_steps);
  EXPECT_DOUBLE_EQ(a.go_to.final_approach.look_s, b.go_to.final_approach.look_s);
  EXPECT_DOUBLE_EQ(a.go_to.final_approach.tolerance_m, b.go_to.final_approach.tolerance_m);
  EXPECT_DOUBLE_EQ(a.go_to.final_no_progress_m, b.go_to.final_no_progress_m);
  EXPECT_DOUBLE_EQ(a.go_to.final_handover_s, b.go_to.final_handover_s);
  EXPECT_DOUBLE_EQ(a.go_to.settle_max_s, b.go_to.settle_max_s);
  EXPECT_DOUBLE_EQ(a.go_to.settle_s, b.go_to.settle_s);
  EXPECT_DOUBLE_EQ(a.idle_time_factor, b.idle_time_factor);
  EXPECT_EQ(s.server.max_sessions, d.server.max_sessions);
  EXPECT_EQ(s.server.handshake_timeout, d.server.handshake_timeout);
}

}  // namespace
}  // namespace panoloc::daemon
