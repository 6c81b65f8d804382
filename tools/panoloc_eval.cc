// panoloc-eval: the paper's section 3 experiments on the fake robot, reproducible.
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <iostream>
#include <sstream>
#include <string>

#include "core/illumination.h"
#include "daemon/config.h"
#include "daemon/presets.h"
#include "tools/eval/experiments.h"
#include "tools/eval/panoset.h"

namespace {

using nlohmann::json;
using panoloc::eval::ExperimentConfig;

const char kUsage[] = R"(usage: panoloc-eval EXPERIMENT [options]

Runs one of the paper's experiments (Visser, Sturm, Groen, section 3) on the fake robot, writes
OUT/EXPERIMENT.json (schema: docs/eval.md) and OUT/EXPERIMENT.png, and prints a summary table.

experiments:
  rotation      learn a spot, turn the robot over 90 degrees in 5-degree steps (figure 4a)
  translation   move along a line through the spot (figure 4b; office: figure 5a)
  grid          99 locations around the spot, error and SNR against distance (figure 5b)
  return        4 spots 1 m from the centre, kidnap and walk back to the centre (figure 6)
  panoset       learn at capture points of a 360-photo set, query every capture point

options:
  --world NAME|FILE   built-in world or world file (defaults: rotation living_room,
                      translation childs_room, grid and return robocup_field, panoset
                      living_room rendered into a synthetic set)
  --seed N            seed of the fake robot and of the experiment (default 1)
  --method LIST       comma-separated methods to compare in one run (default paper):
                      paper  the paper's method as published; return: the daemon with
                             its preset "paper" (panolocd --preset paper)
                      best   heading experiments: refined bearings + heading filter on a
                             drift-corrected spot model; return: the daemon with its
                             defaults (preset "best")
                      return runs every method through the daemon itself: its engine in
                      process, stepped frame by frame, with the method's preset
                      warp   heading experiments: min-warping, a bearing that lets near
                             sectors move more than far ones after a step away from
                             the spot (core/parallax_bearing.h)
  --config FILE       return: a panolocd configuration file (deploy/panolocd.conf's
                      syntax) applied on top of each method's preset
  --look-around DEG   heading experiments: the head pans to +-DEG at each position before the
                      front-facing frames (default 90; 0: front-facing frames only)
  --axial-window N    heading experiments, best: the heading is fitted over the last N frames
                      with the parallax of a step along the body's axis removed (default 40;
                      0: the heading filter alone)
  --out DIR           output folder (default .)
  --quick             fewer samples (smoke runs and tests)
  --no-plot           do not draw the PNG
  --length M          translation: line length in metres (default 1.5; office 14)
  --offset M          translation: distance of the line from the spot (default 0; office 0.8)
  --step M            translation: spacing of the positions (default 0.1)
  --grid-step M       grid: spacing (default 0.3)
  --trials N          return: number of kidnappings (default 50)
  --no-parallax-scale return, best: localization.mcl.parallax_scale false
  --no-camera-offset  return, best: localization.mcl.camera_offset false
  --confidence-spread M
                      return, best: localization.mcl.parallax_confidence_above_spread_m
  --alpha-fast A      return, best: localization.mcl.alpha_fast
  --illumination MODE every experiment: normalise each frame's exposure, gamma and white
                      balance before the colour table (core/illumination.h): off (default,
                      the paper), frame (each frame's own statistics), running (averaged
                      over the last 30 frames)
  --manifest CSV      panoset: a panorama set "image,x_m,y_m,yaw_deg" (testdata/panoramas/)
  --queries CSV       panoset with --manifest: perspective photos as queries as well,
                      "image,fx,fy,cx,cy,yaw_deg,pitch_deg,x_m,y_m" (each photo's pinhole
                      camera in its pixels, the world heading of its optical axis, its pitch
                      up positive, its position); each goes through the robot's pipeline
                      with its own camera, resampled to the robot camera's pixels per degree
                      (docs/real-photos.md)
  --learn-at LIST     panoset: the capture points to learn at, comma-separated indices of the
                      manifest's rows from 0 (default 0); each is learned and queried apart,
                      and with several the daemon's engine learns them all as spots and
                      scores its position estimate at every capture point
  --yaw-step DEG      panoset: query headings every DEG degrees at each capture (default 5)
  --light LIST        panoset: after learning, query again under each light change of a
                      ';'-separated list: "gain=G,gamma=Y,cast=R:G:B", "warm", "cool", or
                      "sweep" (gain x0.7..x1.3, gamma 0.8 and 1.25, +-10 % casts and the two
                      extreme combinations), or
                      a lighting_change of the world (living_room: evening, daylight)
  --vertical-fov DEG  panoset: the vertical field of view of panoramas that are not 2:1
  --capture-points LIST
                      panoset without --manifest: where the synthetic set is rendered,
                      ';'-separated "x,y" offsets in metres from the room's centre (default
                      "0,0;0.5,0;0,0.5;-1,0;0,-1")
  -h, --help          this text
)";

[[noreturn]] void Die(const std::string& msg) {
  std::fprintf(stderr, "panoloc-eval: %s\n", msg.c_str());
  std::exit(1);
}

double ParseDouble(const std::string& flag, const std::string& v) {
  try {
    size_t used = 0;
    const double d = std::stod(v, &used);
    if (used != v.size()) throw std::invalid_argument(v);
    return d;
  } catch (const std::exception&) {
    Die(flag + " needs a number, got '" + v + "'");
  }
}

std::vector<std::string> Split(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string item; std::getline(ss, item, ',');) {
    if (!item.empty()) out.push_back(item);
  }
  return out;
}

std::string Fmt(double v, int prec = 2) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.*f", prec, v);
  return buf;
}

void PrintSummary(const json& r) {
  const std::string exp = r["experiment"];
  std::printf("\n%s on %s, seed %d\n", exp.c_str(), r["world"].get<std::string>().c_str(),
              r["seed"].get<int>());
  if (exp == "panoset") {
    auto row = [](const std::string& label, const json& s) {
      std::printf("  %-44s %6d %9s %9s %6d", label.c_str(), s["samples"].get<int>(),
                  Fmt(s["median_abs_error_deg"]).c_str(), Fmt(s["max_abs_error_deg"]).c_str(),
                  s["within_3_deg"].get<int>());
      // The per-frame uncertainty: best's combined sigma, else the frame's own.
      const json* u = nullptr;
      if (s.contains("uncertainty")) {
        for (const char* key : {"bearing_sigma_deg", "frame_spread_sigma_deg"}) {
          if (!u && s["uncertainty"].contains(key)) u = &s["uncertainty"][key];
        }
      }
      if (u) {
        std::printf(" %8s %7s", Fmt((*u)["median_deg"]).c_str(),
                    Fmt(100.0 * (*u)["coverage_3_sigma"].get<double>(), 0).c_str());
      } else {
        std::printf(" %8s %7s", "-", "-");
      }
      std::printf(" %5d %5d\n", s["ambiguous"].get<int>(), s["unflagged_off_by_10_deg"].get<int>());
    };
    for (auto& [m, s] : r["summary"].items()) {
      std::printf("%s  (%-42s %6s %9s %9s %6s %8s %7s %5s %5s)\n", m.c_str(), "group", "n",
                  "median", "max", "<=3deg", "sigma", "3sig%", "ambig", "wrong");
      row("all", s);
      if (s.contains("by_query")) {
        for (auto& [k, v] : s["by_query"].items()) row("queries: " + k, v);
      }
      for (const char* part : {"by_distance", "by_light", "by_capture"}) {
        if (!s.contains(part)) continue;
        for (auto& [k, v] : s[part].items()) row(k, v);
      }
    }
    if (r.contains("positions")) {
      const json& p = r["positions"]["summary"];
      std::printf("\nposition estimate of the daemon's engine, every learn point a spot (%s):\n",
                  r["positions"]["learned_at"].dump().c_str());
      std::printf("  queries %d, with an estimate %d", p["queries"].get<int>(),
                  p["valid"].get<int>());
      if (p.contains("median_position_error_m")) {
        std::printf(", error median %s m, max %s m, within 0.3 m %d, 3 sigma covers %s %%",
                    Fmt(p["median_position_error_m"], 3).c_str(),
                    Fmt(p["max_position_error_m"], 3).c_str(), p["within_0.3_m"].get<int>(),
                    Fmt(100.0 * p["coverage_3_sigma"].get<double>(), 0).c_str());
      }
      std::printf("\n");
    }
    return;
  }
  if (exp == "return") {
    std::printf("%-8s %7s %8s %12s %12s %10s %10s\n", "method", "trials", "arrived", "median_m",
                "p95_m", "bias_m", "spread_m");
    for (auto& [m, s] : r["summary"].items()) {
      std::printf("%-8s %7d %8d %12s %12s %10s %10s\n", m.c_str(), s["trials"].get<int>(),
                  s["arrived"].get<int>(), Fmt(s["median_final_distance_m"], 3).c_str(),
                  Fmt(s["p95_final_distance_m"], 3).c_str(), Fmt(s["bias_m"], 3).c_str(),
                  Fmt(s["spread_rms_m"], 3).c_str());
    }
  } else {
    std::printf("%-8s %8s %8s %14s %14s %10s %10s\n", "method", "samples", "invalid", "max_abs_deg",
                "median_abs_deg", "min_deg", "max_deg");
    for (auto& [m, s] : r["summary"].items()) {
      std::printf("%-8s %8d %8d %14s %14s %10s %10s\n", m.c_str(), s["samples"].get<int>(),
                  s["invalid"].get<int>(), Fmt(s["max_abs_error_deg"]).c_str(),
                  Fmt(s["median_abs_error_deg"]).c_str(), Fmt(s["min_error_deg"]).c_str(),
                  Fmt(s["max_error_deg"]).c_str());
      if (s.contains("fit_abs_error_deg")) {
        const auto& c = s["fit_abs_error_deg"];
        std::printf("         fit |error| = %s + %s d + %s d^2 (degrees, d in metres)\n",
                    Fmt(c[0]).c_str(), Fmt(c[1]).c_str(), Fmt(c[2]).c_str());
      }
    }
  }
  if (exp == "return") {
    for (auto& [m, s] : r["summary"].items()) {
      if (!s.contains("kidnap")) continue;
      const auto& k = s["kidnap"];
      std::printf(
          "%-8s kidnap recovery (MCL within %s m): %d/%d recovered, %d within 10 s; "
          "median %s s, p95 %s s, max %s s; %d filter restarts (no progress, or 10 s unsure)\n",
          m.c_str(), Fmt(r["config"]["recovered_within_m"], 2).c_str(), k["recovered"].get<int>(),
          k["kidnappings"].get<int>(), k["recovered_within_10s"].get<int>(),
          Fmt(k["recovery_s"]["median"], 1).c_str(), Fmt(k["recovery_s"]["p95"], 1).c_str(),
          Fmt(k["recovery_s"]["max"], 1).c_str(), k.value("filter_restarts", 0));
    }
  }
  if (r.contains("paper")) std::printf("paper: %s\n", r["paper"].dump().c_str());
  if (r.contains("goals")) {
    // Best's goals against every method's figure.
    for (auto& [g, limit] : r["goals"].items()) {
      std::printf("goal %s <= %s:", g.c_str(), Fmt(limit, 2).c_str());
      for (auto& [m, s] : r["summary"].items()) {
        double v = 0.0;
        bool have = true;
        if (g == "max_recovery_s") {
          if (!s.contains("kidnap")) {
            have = false;
          } else {
            const auto& k = s["kidnap"];
            // A kidnapping never recovered counts as missing the goal.
            v = k["recovered"] == k["kidnappings"] ? k["recovery_s"]["max"].get<double>() : 1e9;
          }
        } else if (s.contains(g)) {
          v = s[g];
        } else {
          have = false;
        }
        if (!have) continue;
        std::printf("  %s %s (%s)", m.c_str(), v >= 1e9 ? "not all recovered" : Fmt(v, 2).c_str(),
                    v <= limit.get<double>() ? "met" : "missed");
      }
      std::printf("\n");
    }
  }
}

std::string PlotScript(const char* argv0) {
  std::error_code ec;
  const auto exe = std::filesystem::read_symlink("/proc/self/exe", ec);
  // Next to the binary (the build tree), or PREFIX/share/panoloc (installed).
  for (const auto& dir : {exe.parent_path(), std::filesystem::path(argv0).parent_path()}) {
    for (const auto& p : {dir / "plot_eval.py", dir.parent_path() / "share/panoloc/plot_eval.py"}) {
      if (std::filesystem::exists(p)) return p.string();
    }
  }
  return "";
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fputs(kUsage, stderr);
    return 1;
  }
  std::string experiment = argv[1];
  if (experiment == "-h" || experiment == "--help") {
    std::fputs(kUsage, stdout);
    return 0;
  }
  ExperimentConfig config;
  bool plot = true;
  // Engine options set by --config and single-field flags, applied in their order on top of
  // each method's preset.
  std::vector<std::function<void(panoloc::daemon::EngineOptions*)>> overrides;
  for (int i = 2; i < argc; ++i) {
    const std::string a = argv[i];
    auto value = [&]() -> std::string {
      if (i + 1 >= argc) Die(a + " needs a value");
      return argv[++i];
    };
    if (a == "-h" || a == "--help") {
      std::fputs(kUsage, stdout);
      return 0;
    } else if (a == "--world") {
      config.world = value();
    } else if (a == "--seed") {
      config.seed = static_cast<uint32_t>(ParseDouble(a, value()));
    } else if (a == "--method") {
      config.methods = Split(value());
    } else if (a == "--out") {
      config.out_dir = value();
    } else if (a == "--look-around") {
      config.look_around_deg = ParseDouble(a, value());
    } else if (a == "--axial-window") {
      const double n = ParseDouble(a, value());
      if (!(n == 0 || (n >= 3 && n <= 10000 && n == std::floor(n)))) {
        Die("--axial-window must be 0 or a whole number of frames from 3 to 10000");
      }
      config.axial_window_frames = static_cast<int>(n);
    } else if (a == "--quick") {
      config.quick = true;
    } else if (a == "--no-plot") {
      plot = false;
    } else if (a == "--length") {
      config.length_m = ParseDouble(a, value());
    } else if (a == "--offset") {
      config.offset_m = ParseDouble(a, value());
    } else if (a == "--step") {
      config.step_m = ParseDouble(a, value());
    } else if (a == "--grid-step") {
      config.grid_step_m = ParseDouble(a, value());
    } else if (a == "--trials") {
      config.trials = static_cast<int>(ParseDouble(a, value()));
    } else if (a == "--config") {
      config.engine_config = value();
      const std::string path = config.engine_config;
      overrides.push_back([path](panoloc::daemon::EngineOptions* e) {
        panoloc::daemon::DaemonSettings settings;
        settings.engine = *e;
        if (std::string err = panoloc::daemon::LoadConfigFile(path, &settings); !err.empty()) {
          Die(err);
        }
        *e = settings.engine;
      });
    } else if (a == "--no-parallax-scale") {
      overrides.push_back(
          [](panoloc::daemon::EngineOptions* e) { e->localization.mcl.parallax_scale = false; });
    } else if (a == "--no-camera-offset") {
      overrides.push_back(
          [](panoloc::daemon::EngineOptions* e) { e->localization.mcl.camera_offset = false; });
    } else if (a == "--confidence-spread") {
      const double m = ParseDouble(a, value());
      if (!(m >= 0.0)) Die("--confidence-spread must be >= 0");
      overrides.push_back([m](panoloc::daemon::EngineOptions* e) {
        e->localization.mcl.mcl.parallax_confidence_above_spread_m = m;
      });
    } else if (a == "--alpha-fast") {
      const double rate = ParseDouble(a, value());
      overrides.push_back(
          [rate](panoloc::daemon::EngineOptions* e) { e->localization.mcl.mcl.alpha_fast = rate; });
    } else if (a == "--manifest") {
      config.manifest = value();
    } else if (a == "--queries") {
      config.queries = value();
    } else if (a == "--illumination") {
      const std::string v = value();
      const auto mode = panoloc::core::ParseIlluminationMode(v);
      if (!mode) Die("--illumination must be off, frame or running, got '" + v + "'");
      config.runner.illumination.mode = *mode;
      const auto m = *mode;  // return through the daemon's engine
      overrides.push_back(
          [m](panoloc::daemon::EngineOptions* e) { e->calibration.illumination = m; });
    } else if (a == "--learn-at") {
      config.learn_at.clear();
      for (const std::string& item : Split(value())) {
        const double n = ParseDouble(a, item);
        if (!(n >= 0 && n < 1e6 && n == std::floor(n))) {
          Die("--learn-at takes capture indices (whole numbers from 0), got '" + item + "'");
        }
        config.learn_at.push_back(static_cast<int>(n));
      }
      if (config.learn_at.empty()) Die("--learn-at needs at least one capture index");
    } else if (a == "--yaw-step") {
      config.yaw_step_deg = ParseDouble(a, value());
      if (!(config.yaw_step_deg >= 0.1 && config.yaw_step_deg <= 360.0)) {
        Die("--yaw-step must be in [0.1, 360] degrees");
      }
    } else if (a == "--light") {
      config.light_spec = value();
    } else if (a == "--capture-points") {
      config.capture_offsets.clear();
      std::stringstream list(value());
      for (std::string item; std::getline(list, item, ';');) {
        const std::vector<std::string> xy = Split(item);
        if (xy.size() != 2) Die("--capture-points takes \"x,y;x,y;...\", got '" + item + "'");
        const double x = ParseDouble(a, xy[0]), y = ParseDouble(a, xy[1]);
        if (!(std::abs(x) <= 100 && std::abs(y) <= 100)) {
          Die("--capture-points: '" + item + "' is more than 100 m from the room's centre");
        }
        config.capture_offsets.push_back({x, y});
      }
      if (config.capture_offsets.empty()) Die("--capture-points needs at least one point");
    } else if (a == "--vertical-fov") {
      config.vertical_fov_deg = ParseDouble(a, value());
      if (!(config.vertical_fov_deg > 0 && config.vertical_fov_deg <= 180)) {
        Die("--vertical-fov must be in (0, 180] degrees");
      }
    } else {
      Die("unknown option '" + a + "' (try --help)");
    }
  }
  auto engine_options = [&](const std::string& preset) {
    panoloc::daemon::DaemonSettings settings;
    if (std::string e = panoloc::daemon::ApplyPreset(preset, &settings); !e.empty()) Die(e);
    for (const auto& apply : overrides) apply(&settings.engine);
    if (std::string e = settings.engine.Validate(); !e.empty()) Die(e);
    return settings.engine;
  };
  config.engine = engine_options("best");
  for (const std::string& m : config.methods) {
    if (panoloc::daemon::FindPreset(m)) config.engine_by_method[m] = engine_options(m);
  }
  try {
    panoloc::eval::CheckMethods(config.methods);
  } catch (const std::exception& e) {
    Die(e.what());
  }
  // The output folder is checked before any work: a run must not end without its results.
  {
    std::error_code ec;
    const std::filesystem::path out(config.out_dir);
    if (std::filesystem::exists(out, ec) && !std::filesystem::is_directory(out, ec)) {
      Die("--out " + config.out_dir + " is not a folder (it names a file)");
    }
    std::filesystem::create_directories(out, ec);
    if (ec) Die("--out " + config.out_dir + ": cannot create the folder: " + ec.message());
    const std::filesystem::path probe = out / (experiment + ".json.partial");
    std::ofstream test(probe);
    if (!test) Die("--out " + config.out_dir + ": cannot write there");
    test.close();
    std::filesystem::remove(probe, ec);
  }
  if (experiment != "panoset") {
    if (!config.light_spec.empty() || config.learn_at != std::vector<int>{0} ||
        config.vertical_fov_deg > 0 || config.yaw_step_deg != 5.0) {
      Die("--learn-at, --yaw-step, --light and --vertical-fov are panoset options");
    }
    if (!config.manifest.empty()) Die("--manifest is a panoset option");
    if (!config.queries.empty()) Die("--queries is a panoset option");
  }
  auto progress = [](const std::string& line) { std::fprintf(stderr, "  %s\n", line.c_str()); };
  json result;
  try {
    if (experiment == "rotation") {
      result = panoloc::eval::RunRotation(config, progress);
    } else if (experiment == "translation") {
      result = panoloc::eval::RunTranslation(config, progress);
    } else if (experiment == "grid") {
      result = panoloc::eval::RunGrid(config, progress);
    } else if (experiment == "return") {
      result = panoloc::eval::RunReturn(config, progress);
    } else if (experiment == "panoset") {
      result = panoloc::eval::RunPanoset(config, progress);
    } else {
      Die("unknown experiment '" + experiment + "' (rotation, translation, grid, return, panoset)");
    }
  } catch (const std::exception& e) {
    Die(e.what());
  }
  const std::string json_path =
      (std::filesystem::path(config.out_dir) / (experiment + ".json")).string();
  {
    std::ofstream json_out(json_path);
    json_out << result.dump(1) << "\n";
    json_out.close();
    if (!json_out) {
      std::fputs(result.dump(1).c_str(), stdout);
      Die("cannot write " + json_path + " (the results are above, on standard output)");
    }
  }
  std::printf("wrote %s\n", json_path.c_str());
  PrintSummary(result);
  if (plot) {
    const std::string script = PlotScript(argv[0]);
    const std::string png =
        (std::filesystem::path(config.out_dir) / (experiment + ".png")).string();
    const char* python = access("/usr/bin/python3", X_OK) == 0 ? "/usr/bin/python3" : "python3";
    if (script.empty()) {
      std::fprintf(stderr,
                   "panoloc-eval: plot_eval.py not found next to the binary or in "
                   "../share/panoloc; no figure\n");
    } else {
      const std::string cmd =
          std::string(python) + " '" + script + "' '" + json_path + "' '" + png + "'";
      if (std::system(cmd.c_str()) != 0) {
        std::fprintf(stderr, "panoloc-eval: plotting failed (is python3-matplotlib installed?)\n");
        return 3;
      }
      std::printf("wrote %s\n", png.c_str());
    }
  }
  return 0;
}
