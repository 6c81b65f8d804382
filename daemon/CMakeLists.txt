# panolocd: the server, sessions, framing, auth, the engine and the robot backends.
find_package(Boost 1.74 REQUIRED COMPONENTS program_options)
find_package(OpenSSL 3 REQUIRED)

# The network front, independent of the engine (tests drive it with a fake Service).
add_library(panoloc_daemon_net STATIC
  access.cc
  log.cc
  server.cc
  service.cc
  tls.cc
  token.cc
)
target_include_directories(panoloc_daemon_net PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(panoloc_daemon_net PUBLIC panoloc_proto Boost::headers Threads::Threads
                      panoloc_fingerprint OpenSSL::SSL OpenSSL::Crypto)


# The robot link's codec (proto/link.proto), shared by the daemon and the robot-side programs.
find_package(JPEG REQUIRED)
add_library(panoloc_link STATIC link_codec.cc)
target_include_directories(panoloc_link PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(panoloc_link PUBLIC panoloc_proto panoloc_core PRIVATE JPEG::JPEG)

# The engine, its robot backends and configuration.
add_library(panoloc_daemon STATIC
  config.cc
  engine.cc
  engine_core.cc
  particle_tap.cc
  position_estimator.cc
  presets.cc
  request_checks.cc
  sim_robot.cc
  link_robot.cc
  recorder.cc
  systemd_notify.cc
  teleport_guard.cc
)
target_link_libraries(panoloc_daemon PUBLIC panoloc_daemon_net panoloc_core panoloc_storage
                      panoloc_sim panoloc_link)

# The web companion's gateway, with the files of web/ built in.
find_package(nlohmann_json 3 REQUIRED)
file(GLOB PANOLOC_WEB_FILES CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/web/*.html
     ${PROJECT_SOURCE_DIR}/web/*.js ${PROJECT_SOURCE_DIR}/web/*.css)
list(FILTER PANOLOC_WEB_FILES EXCLUDE REGEX "/web/test/")
set(PANOLOC_WEB_ASSETS_CC ${CMAKE_CURRENT_BINARY_DIR}/web_assets.cc)
add_custom_command(
  OUTPUT ${PANOLOC_WEB_ASSETS_CC}
  COMMAND ${CMAKE_COMMAND} -DOUTPUT=${PANOLOC_WEB_ASSETS_CC} "-DINPUTS=${PANOLOC_WEB_FILES}"
          -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_web.cmake
  DEPENDS ${PANOLOC_WEB_FILES} ${CMAKE_CURRENT_SOURCE_DIR}/embed_web.cmake
  COMMENT "embedding web/"
  VERBATIM)
find_package(PNG REQUIRED)
add_library(panoloc_web STATIC web_gateway.cc spot_picture.cc ${PANOLOC_WEB_ASSETS_CC})
target_link_libraries(panoloc_web PUBLIC panoloc_daemon_net panoloc_json panoloc_storage
                      PRIVATE PNG::PNG)

# The announcement on the network (mDNS/DNS-SD through Avahi; without libavahi-client the
# daemon is built without it: cmake/PanolocAvahi.cmake).
include(PanolocAvahi)
add_library(panoloc_discovery STATIC discovery.cc)
target_link_libraries(panoloc_discovery PUBLIC panoloc_daemon_net panoloc_discover)
if(PANOLOC_HAVE_AVAHI)
  target_compile_definitions(panoloc_discovery PRIVATE PANOLOC_HAVE_AVAHI)
  target_link_libraries(panoloc_discovery PRIVATE PkgConfig::AVAHI)
endif()

add_executable(panolocd main.cc)
target_link_libraries(panolocd PRIVATE panoloc_daemon panoloc_web panoloc_discovery
                      Boost::program_options)
set_target_properties(panolocd PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)

panoloc_test(config_test LIBS panoloc_daemon)
if(TARGET config_test)
  target_compile_definitions(config_test PRIVATE PANOLOC_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()

panoloc_test(position_estimator_test LIBS panoloc_daemon panoloc_core_testing)
panoloc_test(engine_test LIBS panoloc_daemon TIMEOUT 600)  # 171 s alone on 2 cores
if(TARGET engine_test)
  # The go-to demos are a second ctest entry, so that ctest -j runs them beside the rest.
  get_test_property(engine_test TIMEOUT engine_test_timeout)
  set_tests_properties(engine_test PROPERTIES ENVIRONMENT "GTEST_FILTER=-EngineGotoTest.*")
  add_test(NAME engine_goto_test COMMAND engine_test)
  set_tests_properties(engine_goto_test PROPERTIES ENVIRONMENT "GTEST_FILTER=EngineGotoTest.*"
                       TIMEOUT ${engine_test_timeout})
endif()
panoloc_test(engine_heading_test LIBS panoloc_daemon)
panoloc_test(link_robot_test LIBS panoloc_daemon TIMEOUT 60)
panoloc_test(systemd_notify_test LIBS panoloc_daemon)
if(TARGET systemd_notify_test)  # it also runs the real panolocd
  target_compile_definitions(systemd_notify_test PRIVATE PANOLOCD_PATH="$<TARGET_FILE:panolocd>")
  add_dependencies(systemd_notify_test panolocd)
endif()
panoloc_test(log_test LIBS panoloc_daemon_net)
panoloc_test(access_test LIBS panoloc_daemon_net)
panoloc_test(recorder_test LIBS panoloc_daemon)
panoloc_test(particle_tap_test LIBS panoloc_daemon panoloc_core_testing)
panoloc_test(spot_picture_test LIBS panoloc_web PNG::PNG)

# Install rules for the programs, the systemd unit and the example configuration.
include(${PROJECT_SOURCE_DIR}/deploy/install.cmake)

# The robot link's cost per frame (encode, decode, a lockstep round trip over loopback).
if(PANOLOC_BUILD_BENCHMARKS)
  add_executable(panoloc_link_benchmark link_benchmark.cc)
  target_link_libraries(panoloc_link_benchmark PRIVATE panoloc_daemon benchmark::benchmark)
endif()

# What TLS adds to a status round trip and to a connect (plain against TLS, over loopback).
if(PANOLOC_BUILD_BENCHMARKS AND "client" IN_LIST PANOLOC_MODULES)
  add_executable(panoloc_tls_benchmark tls_benchmark.cc)
  target_link_libraries(panoloc_tls_benchmark PRIVATE panoloc_daemon_net panoloc_client
                        benchmark::benchmark)
endif()

# The engine's longest answer time while the spot set changes (daemon/stall_benchmark.cc).
if(PANOLOC_BUILD_BENCHMARKS)
  add_executable(panoloc_stall_benchmark stall_benchmark.cc)
  target_link_libraries(panoloc_stall_benchmark PRIVATE panoloc_daemon)
endif()
