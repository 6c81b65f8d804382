#include "daemon/presets.h"

namespace panoloc::daemon {

namespace {

// The paper (section 2): the learned model as scanned (no drift correction, no check of a turn
// the odometry did not see), one spot aligned per frame with the sliding confidence average of
// 0.2 per visit, equation (6) for the position and the imprinted target, no heading filter; the
// robot looks around for 2 s before it walks and arrives once equation (6) puts it within
// 0.12 m for 5 updates (core::GotoOptions' values).
constexpr std::string_view kPaperConfig = R"(
learning { drift_correction: false unseen_turn_check: false }
localization {
  position_method: "multi_spot"
  match_all_spots: false
  smoothing: 0.2
  normalization: "none"
  heading_filter: false
  memorize_turn_rate_deg_s: 0
}
go_to { arrival_radius_m: 0.12 arrival_updates: 5 settle_s: 2 }
)";

}  // namespace

const std::vector<Preset>& Presets() {
  static const std::vector<Preset> presets = {
      {"best", "the daemon's defaults (Monte Carlo localization, drift-corrected learning)", ""},
      {"paper", "the method as published: equation (6), one spot per frame, no filters",
       kPaperConfig},
  };
  return presets;
}

const Preset* FindPreset(std::string_view name) {
  for (const Preset& p : Presets()) {
    if (p.name == name) return &p;
  }
  return nullptr;
}

std::string PresetNames() {
  std::string out;
  for (const Preset& p : Presets()) {
    if (!out.empty()) out += ", ";
    out += p.name;
  }
  return out;
}

std::string ApplyPreset(std::string_view name, DaemonSettings* settings) {
  const Preset* p = FindPreset(name);
  if (!p) return "unknown preset '" + std::string(name) + "' (presets: " + PresetNames() + ")";
  return ApplyConfigText(std::string(p->config_text), "preset " + std::string(name), settings);
}

}  // namespace panoloc::daemon
