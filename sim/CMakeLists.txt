# The simulated world and the fake robot (docs/architecture.md): world files, rendering, kinematics,
# walking with odometry noise.
find_package(PNG REQUIRED)
find_package(JPEG REQUIRED)

# The built-in worlds are compiled in, so that BuiltinWorld() works from any directory.
file(GLOB PANOLOC_BUILTIN_WORLDS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/worlds/*.textproto)
list(SORT PANOLOC_BUILTIN_WORLDS)
set(PANOLOC_BUILTIN_WORLDS_CC ${CMAKE_CURRENT_BINARY_DIR}/builtin_worlds.cc)
add_custom_command(
  OUTPUT ${PANOLOC_BUILTIN_WORLDS_CC}
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${PANOLOC_BUILTIN_WORLDS_CC}
          "-DINPUTS=${PANOLOC_BUILTIN_WORLDS}" -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_worlds.cmake
  DEPENDS ${PANOLOC_BUILTIN_WORLDS} ${CMAKE_CURRENT_SOURCE_DIR}/embed_worlds.cmake
  COMMENT "Embedding the built-in worlds"
  VERBATIM)

add_library(panoloc_sim STATIC
  fake_robot.cc
  image_io.cc
  internal/surface_raster.cc
  kinematics.cc
  renderer.cc
  world.cc
  ${PANOLOC_BUILTIN_WORLDS_CC}
)
target_include_directories(panoloc_sim PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(panoloc_sim PUBLIC panoloc_core panoloc_proto Eigen3::Eigen
                      PRIVATE PNG::PNG JPEG::JPEG)
set_target_properties(panoloc_sim PROPERTIES POSITION_INDEPENDENT_CODE ON)

panoloc_test(world_test LIBS panoloc_sim)
panoloc_test(kinematics_test LIBS panoloc_sim)
panoloc_test(renderer_test LIBS panoloc_sim)
panoloc_test(fake_robot_test LIBS panoloc_sim)
panoloc_test(panorama_test LIBS panoloc_sim PNG::PNG)
panoloc_test(builtin_worlds_test LIBS panoloc_sim)
panoloc_test(image_io_test LIBS panoloc_sim)
if(TARGET image_io_test)
  target_compile_definitions(image_io_test PRIVATE
                             PANOLOC_FUZZ_CORPUS_DIR="${PROJECT_SOURCE_DIR}/fuzz/corpus")
endif()

if(PANOLOC_BUILD_BENCHMARKS)
  add_executable(panoloc_sim_benchmark render_benchmark.cc)
  target_link_libraries(panoloc_sim_benchmark PRIVATE panoloc_sim benchmark::benchmark)
endif()

# A developer's tool: renders views of a world to PNG.
add_executable(panoloc_render_view render_view_main.cc)
target_link_libraries(panoloc_render_view PRIVATE panoloc_sim)
