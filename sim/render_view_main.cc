// panoloc_render_view: renders what the fake robot's camera sees, to a PNG, for looking at
// worlds while writing them.
//
//   panoloc_render_view WORLD X Y HEADING_DEG OUT.png [PAN_DEG [TILT_DEG [NECK_DEG]]]
//   panoloc_render_view WORLD X Y strip OUT.png     (8 views, 45 degrees apart, side by side)
//
// WORLD is a built-in world's name or a world file; a panorama set is given by its .csv manifest.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <string>

#include "sim/image_io.h"
#include "sim/kinematics.h"
#include "sim/renderer.h"
#include "sim/world.h"

using namespace panoloc;

int main(int argc, char** argv) {
  if (argc < 6) {
    std::fprintf(stderr,
                 "usage: %s WORLD X Y HEADING_DEG|strip OUT.png [PAN_DEG [TILT_DEG [NECK_DEG]]]\n",
                 argv[0]);
    return 2;
  }
  try {
    const std::string name = argv[1];
    std::shared_ptr<const sim::World> world;
    if (name.size() > 4 && name.substr(name.size() - 4) == ".csv") {
      world = sim::LoadPanoramaSet(name);
    } else if (name.find('.') != std::string::npos || name.find('/') != std::string::npos) {
      world = sim::LoadWorldFile(name);
    } else {
      world = sim::BuiltinWorld(name);
    }
    const double x = std::atof(argv[2]), y = std::atof(argv[3]);
    const double deg = M_PI / 180.0;
    core::JointState joints;
    if (argc > 6) joints.head_pan = std::atof(argv[6]) * deg;
    if (argc > 7) joints.head_tilt = std::atof(argv[7]) * deg;
    if (argc > 8) joints.neck_tilt = std::atof(argv[8]) * deg;
    core::CameraIntrinsics intrinsics;
    sim::Renderer renderer(world, intrinsics);
    sim::RenderSettings settings;
    const bool strip = std::string(argv[4]) == "strip";
    const int views = strip ? 8 : 1;
    sim::RgbImage out(intrinsics.width * views, intrinsics.height);
    for (int v = 0; v < views; ++v) {
      const double heading = strip ? -v * 45.0 * deg : std::atof(argv[4]) * deg;
      const sim::CameraPose pose =
          sim::CameraPoseInWorld(sim::RobotGeometry(), x, y, heading, joints);
      sim::RgbImage frame;
      renderer.RenderRgb(pose, settings, &frame);
      for (int r = 0; r < frame.height; ++r) {
        for (int c = 0; c < frame.width; ++c) {
          const uint8_t* p = frame.Pixel(c, r);
          uint8_t* o = out.Pixel(v * intrinsics.width + c, r);
          o[0] = p[0];
          o[1] = p[1];
          o[2] = p[2];
        }
      }
    }
    std::string error;
    if (!sim::SavePng(argv[5], out, &error)) {
      std::fprintf(stderr, "%s\n", error.c_str());
      return 1;
    }
  } catch (const std::exception& e) {
    std::fprintf(stderr, "%s\n", e.what());
    return 1;
  }
  return 0;
}
