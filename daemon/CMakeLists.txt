# panolocd: the server, sessions, framing, auth, the engine and the robot backends.
find_package(Boost 1.74 REQUIRED COMPONENTS program_options)

# The network front, independent of the engine (tests drive it with a fake Service).
add_library(panoloc_daemon_net STATIC
  server.cc
  service.cc
  token.cc
)
target_include_directories(panoloc_daemon_net PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(panoloc_daemon_net PUBLIC panoloc_proto Boost::headers Threads::Threads)


# The engine, its robot backends and configuration.
add_library(panoloc_daemon STATIC
  config.cc
  engine.cc
  position_estimator.cc
  sim_robot.cc
)
target_link_libraries(panoloc_daemon PUBLIC panoloc_daemon_net panoloc_core panoloc_storage
                      panoloc_sim)

add_executable(panolocd main.cc)
target_link_libraries(panolocd PRIVATE panoloc_daemon Boost::program_options)
set_target_properties(panolocd PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)

panoloc_test(config_test LIBS panoloc_daemon)
if(TARGET config_test)
  target_compile_definitions(config_test PRIVATE PANOLOC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()

panoloc_test(position_estimator_test LIBS panoloc_daemon panoloc_core_testing)
panoloc_test(engine_test LIBS panoloc_daemon)

# Install rules for the programs, the systemd unit and the example configuration.
include(${PROJECT_SOURCE_DIR}/deploy/install.cmake)
