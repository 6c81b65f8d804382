#ifndef PANOLOC_TOOLS_EVAL_PANOSET_H_
#define PANOLOC_TOOLS_EVAL_PANOSET_H_

// panoset: the heading methods on a set of real (or rendered) 360-degree photos. The fake robot
// stands at a learn point (a capture point of the set), calibrates and learns there, and is then
// put at every capture point facing every `yaw_step_deg`; its camera sees the photo of the
// nearest capture point from that point. Optionally the light changes after learning.

#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "sim/renderer.h"
#include "sim/world.h"
#include "tools/eval/experiments.h"

namespace panoloc::eval {

// Reads and checks a panorama manifest "image,x_m,y_m,yaw_deg" (a UTF-8 byte order mark and
// RFC 4180 quoted fields are accepted; '#' lines and blank lines are skipped) and loads every
// image. Refuses, naming the file and line: a bad header or row, a number that is not finite or
// out of range (positions within 10 km, yaws within +-720 degrees), a missing, unreadable or
// truncated image, an image smaller than 64 x 32, and an image that is not 2:1 (the full sphere)
// unless `vertical_fov_deg` is given and matches its square pixels. Throws sim::WorldError.
std::shared_ptr<const sim::World> LoadPanoramaManifest(const std::string& path,
                                                       double vertical_fov_deg);

// Parses a light change "gain=G,gamma=Y,cast=R:G:B" (every key optional; cast multiplies the
// red, green and blue channels), "warm" / "cool" (a cast of +-10 %: 1.1:1:0.9 / 0.9:1:1.1), or
// the name of one of `world`'s lighting changes (when given). Throws std::invalid_argument
// naming the bad part.
sim::LightChange ParseLightChange(const std::string& spec, const sim::World* world = nullptr);
// A list of light changes separated by ';', or "sweep": gain x0.7, x0.8, x1.2, x1.3, gamma 0.8
// and 1.25, a warm and a cool cast of 10 %, and the two extreme combinations of all three.
std::vector<std::pair<std::string, sim::LightChange>> ParseLightList(
    const std::string& spec, const sim::World* world = nullptr);

// Runs panoset (docs/eval.md): JSON with samples (each naming its image, capture point,
// position, learn point, distance and light) and summaries per method, per learn point, per
// capture point, per distance band and per light change.
nlohmann::json RunPanoset(const ExperimentConfig& config, const ProgressFn& progress);

}  // namespace panoloc::eval

#endif  // PANOLOC_TOOLS_EVAL_PANOSET_H_
