#include "core/calibration_procedure.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <numbers>
#include <set>

#include "core/horizon.h"
#include "core/testing/synthetic_panorama.h"

namespace panoloc::core {
namespace {

constexpr double kDeg = std::numbers::pi / 180.0;

// A frame of the synthetic scene as a camera setting would expose it: settings far from 4 are
// too dark or too bright (clipped).
YCbCrImage Exposed(const testing::SyntheticPanorama& scene, int setting, double pan_rad,
                   uint32_t seed) {
  CameraIntrinsics cam;
  cam.width = 208;
  cam.height = 160;
  JointState j;
  j.head_pan = pan_rad;
  YCbCrImage img = scene.RenderImage(ViewGeometry::FromJoints(cam, j, 0.0), 0.0, 2.0, seed);
  const double gain = std::pow(1.6, setting - 4);
  for (size_t i = 0; i < img.data.size(); i += 3) {
    img.data[i] = static_cast<uint8_t>(std::clamp(img.data[i] * gain, 0.0, 255.0));
  }
  return img;
}

TEST(CalibrationProcedureTest, ChoosesTheExposureThenLearnsTheColours) {
  const testing::SyntheticPanorama scene(3);
  CalibrationOptions o;
  o.sweep_frames = 20;
  o.pixel_stride = 13;
  CalibrationProcedure proc(o);
  CalibrationCommand cmd = proc.Start();
  double pan = 0;
  int frames = 0;
  std::set<int> settings_tried;
  while (!cmd.done && frames < 500) {
    settings_tried.insert(cmd.camera_setting);
    // The head follows the command at up to 10 degrees a frame.
    pan += std::clamp(cmd.head_pan_target_rad - pan, -10 * kDeg, 10 * kDeg);
    cmd = proc.OnFrame(Exposed(scene, cmd.camera_setting, pan, frames), pan);
    ++frames;
  }
  ASSERT_TRUE(cmd.done);
  // 9 settings, each after 2 settling frames, then 2 more settling frames and the 20-frame sweep.
  EXPECT_EQ(frames, 9 * 3 + 2 + 20);
  EXPECT_EQ(settings_tried.size(), 9u);
  const CalibrationResult& r = proc.result();
  EXPECT_EQ(r.camera_setting, 4);
  EXPECT_EQ(r.exposure_scores.size(), 9u);
  EXPECT_EQ(r.table.num_classes(), 10);
  // The sweep reached both sides: every palette colour is seen and gets a class of its own.
  std::set<int> classes;
  for (const YCbCr& c : testing::SyntheticPanorama::Palette()) classes.insert(r.table.Classify(c));
  EXPECT_GE(classes.size(), 9u);
}

TEST(CalibrationProcedureTest, ResultBeforeDoneIsALogicError) {
  CalibrationProcedure proc(CalibrationOptions{});
  proc.Start();
  EXPECT_THROW(proc.result(), std::logic_error);
  CalibrationOptions bad;
  bad.sweep_frames = 0;
  EXPECT_NE(bad.Validate().find("sweep_frames"), std::string::npos);
}

}  // namespace
}  // namespace panoloc::core
