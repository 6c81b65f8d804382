#ifndef PANOLOC_DAEMON_PRESETS_H_
#define PANOLOC_DAEMON_PRESETS_H_

// Named configurations of the daemon: each is configuration text (proto/config.proto's syntax)
// applied on top of the defaults, before any --config file. "best" is the defaults themselves;
// "paper" is the method as Visser, Sturm and Groen published it. `panolocd --preset NAME` runs
// the daemon with one; panoloc-eval's methods are these presets, so an experiment's figures are
// the daemon's with that preset.

#include <string>
#include <string_view>
#include <vector>

#include "daemon/config.h"

namespace panoloc::daemon {

struct Preset {
  std::string_view name;
  std::string_view summary;      // one line, for --help
  std::string_view config_text;  // proto/config.proto text format; empty: the defaults
};

// Every preset, "best" first.
const std::vector<Preset>& Presets();

// The preset of that name, or nullptr.
const Preset* FindPreset(std::string_view name);

// "best, paper": the names, for messages.
std::string PresetNames();

// Applies the preset's configuration to `settings`; returns "" or an error naming the preset.
std::string ApplyPreset(std::string_view name, DaemonSettings* settings);

}  // namespace panoloc::daemon

#endif  // PANOLOC_DAEMON_PRESETS_H_
