#ifndef PANOLOC_SIM_INTERNAL_BUILTIN_WORLDS_H_
#define PANOLOC_SIM_INTERNAL_BUILTIN_WORLDS_H_

// The text of sim/worlds/*.textproto, embedded at build time (sim/embed_worlds.cmake).

namespace panoloc::sim::internal {

struct BuiltinWorldSource {
  const char* name;  // the file's stem
  const char* text;
};

extern const BuiltinWorldSource kBuiltinWorlds[];
extern const int kNumBuiltinWorlds;

}  // namespace panoloc::sim::internal

#endif  // PANOLOC_SIM_INTERNAL_BUILTIN_WORLDS_H_
