# Tests across modules: the daemon's server with the real client over loopback, and the real
# panolocd binary with the fake robot driven by the real client and CLI.
# Each needs its modules in PANOLOC_MODULES.
if(PANOLOC_BUILD_TESTS)
  # Running the real programs: a command line, a file, a temporary directory, a figure.
  add_library(panoloc_test_support STATIC test_support.cc)
  target_link_libraries(panoloc_test_support PUBLIC GTest::gtest)
  target_include_directories(panoloc_test_support PUBLIC ${PROJECT_SOURCE_DIR})
endif()
if(TARGET panoloc_daemon_net AND TARGET panoloc_client)
  panoloc_test(server_client_test LIBS panoloc_daemon_net panoloc_client TIMEOUT 60)
endif()

if(PANOLOC_BUILD_TESTS AND TARGET panolocd AND TARGET panoloc)
  panoloc_test(daemon_test LIBS panoloc_client panoloc_test_support TIMEOUT 300 LABELS integration)
  target_compile_definitions(daemon_test PRIVATE
    PANOLOCD_PATH="$<TARGET_FILE:panolocd>" PANOLOC_PATH="$<TARGET_FILE:panoloc>")
  add_dependencies(daemon_test panolocd panoloc)
endif()

# The CLI as scripts use it (JSON, exit codes, messages) against the real panolocd.
if(PANOLOC_BUILD_TESTS AND TARGET panolocd AND TARGET panoloc)
  panoloc_test(cli_test LIBS panoloc_client TIMEOUT 300 LABELS integration)
  target_compile_definitions(cli_test PRIVATE
    PANOLOCD_PATH="$<TARGET_FILE:panolocd>" PANOLOC_PATH="$<TARGET_FILE:panoloc>")
  add_dependencies(cli_test panolocd panoloc)
endif()

# Discovery: `panoloc discover` finds panolocd through Avahi (skipped, saying why, without a
# running Avahi daemon).
if(PANOLOC_BUILD_TESTS AND TARGET panolocd AND TARGET panoloc)
  panoloc_test(discovery_test LIBS panoloc_client TIMEOUT 180 LABELS integration)
  target_compile_definitions(discovery_test PRIVATE
    PANOLOCD_PATH="$<TARGET_FILE:panolocd>" PANOLOC_PATH="$<TARGET_FILE:panoloc>")
  add_dependencies(discovery_test panolocd panoloc)
endif()

# The web companion page in headless Chromium against panolocd --web-port (docs/web.md).
if(PANOLOC_BUILD_TESTS AND TARGET panolocd)
  set(PANOLOC_CHROMIUM /usr/bin/chromium CACHE FILEPATH "Chromium for the web page test")
  add_test(NAME web_page_test
           COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/web/test/page_test.py
                   --daemon $<TARGET_FILE:panolocd> --chromium ${PANOLOC_CHROMIUM}
                   --out ${PROJECT_BINARY_DIR}/web_test)
  set_tests_properties(web_page_test PROPERTIES TIMEOUT 300 LABELS integration)
endif()

# Checks of the source tree itself: formatting, the layering of core/, no development history.
if(PANOLOC_BUILD_TESTS)
  add_test(NAME check_format
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tree/check_format.sh ${PROJECT_SOURCE_DIR})
  add_test(NAME check_core_includes
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tree/check_core_includes.sh ${PROJECT_SOURCE_DIR})
  add_test(NAME check_history
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tree/check_history.sh ${PROJECT_SOURCE_DIR})
  add_test(NAME check_history_test
           COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/tree/check_history_test.sh ${PROJECT_SOURCE_DIR})
  set_tests_properties(check_history check_history_test PROPERTIES LABELS tree TIMEOUT 120)
  set_tests_properties(check_format check_core_includes PROPERTIES LABELS tree TIMEOUT 120)
endif()

# The robot link end to end: panolocd --robot link:... with panoloc-simbot in another process.
if(PANOLOC_BUILD_TESTS AND TARGET panolocd AND TARGET panoloc AND TARGET panoloc-simbot)
  panoloc_test(link_test LIBS panoloc_client panoloc_test_support TIMEOUT 400 LABELS integration)
  target_compile_definitions(link_test PRIVATE PANOLOCD_PATH="$<TARGET_FILE:panolocd>"
    PANOLOC_PATH="$<TARGET_FILE:panoloc>" SIMBOT_PATH="$<TARGET_FILE:panoloc-simbot>")
  add_dependencies(link_test panolocd panoloc panoloc-simbot)
endif()

# The reference robot bridge (bridge/, Python) and its test against the real panolocd.
add_subdirectory(${PROJECT_SOURCE_DIR}/bridge ${PROJECT_BINARY_DIR}/bridge)

# Configure options, install rules, the Debian package and systemd notification (deploy/).
include(${PROJECT_SOURCE_DIR}/deploy/tests.cmake)

# Range checks at the boundaries (requests, stored records, spot files, the filter's bounds).
find_package(SQLite3 REQUIRED)
panoloc_test(range_checks_test LIBS panoloc_daemon panoloc_storage SQLite::SQLite3)

# The server under hostile clients: the limits of docs/protocol.md, with a fake engine.
panoloc_test(server_limits_test LIBS panoloc_daemon_net panoloc_client TIMEOUT 120)

# The real panolocd against hostile requests and a damaged or shared data directory.
if(PANOLOC_BUILD_TESTS AND TARGET panolocd)
  panoloc_test(daemon_security_test LIBS panoloc_client panoloc_test_support panoloc_storage SQLite::SQLite3
               TIMEOUT 120 LABELS integration)
  target_compile_definitions(daemon_security_test PRIVATE PANOLOCD_PATH="$<TARGET_FILE:panolocd>")
  add_dependencies(daemon_security_test panolocd)
endif()

# A full disk (a small tmpfs; skipped where it cannot be mounted).
panoloc_test(disk_full_test LIBS panoloc_storage TIMEOUT 60)

# SIGKILLs during imports, renames and forgets (scripts/kill_loop.sh runs more of them).
if(PANOLOC_BUILD_TESTS AND TARGET panolocd)
  panoloc_test(kill_loop_test LIBS panoloc_client panoloc_storage SQLite::SQLite3
               TIMEOUT 240 LABELS integration)
  target_compile_definitions(kill_loop_test PRIVATE PANOLOCD_PATH="$<TARGET_FILE:panolocd>")
  add_dependencies(kill_loop_test panolocd)
endif()

# Transport security: TLS with a pinned certificate, the key kept across restarts, --insecure.
if(PANOLOC_BUILD_TESTS AND TARGET panolocd AND TARGET panoloc)
  panoloc_test(tls_test LIBS panoloc_client panoloc_test_support TIMEOUT 240 LABELS integration)
  target_compile_definitions(tls_test PRIVATE PANOLOCD_PATH="$<TARGET_FILE:panolocd>"
                             PANOLOC_PATH="$<TARGET_FILE:panoloc>")
  add_dependencies(tls_test panolocd panoloc)
endif()

# The web gateway's bound on replies a WebSocket's client has not collected.
if(PANOLOC_BUILD_TESTS AND TARGET panoloc_web)
  panoloc_test(web_limits_test LIBS panoloc_web panoloc_daemon_net TIMEOUT 120)
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    target_compile_options(web_limits_test PRIVATE -Wno-maybe-uninitialized)  # as watch_token_test
  endif()
endif()

# The watch token: read-only sessions on the TCP API and the web gateway, the token files.
if(PANOLOC_BUILD_TESTS AND TARGET panolocd AND TARGET panoloc_web AND TARGET panoloc_client)
  panoloc_test(watch_token_test LIBS panoloc_web panoloc_daemon_net panoloc_client
               panoloc_test_support TIMEOUT 60)
  target_compile_definitions(watch_token_test PRIVATE PANOLOCD_PATH="$<TARGET_FILE:panolocd>")
  # Boost.Beast's HTTP response parser trips GCC 12's maybe-uninitialized on boost::optional
  # (a false positive in /usr/include/boost/beast/http/impl/basic_parser.hpp) at -O2 with the
  # sanitizers; the test reads HTTP responses with it.
  if(CMAKE_CXX_COMPILER_ID STREQUAL "GNU")
    target_compile_options(watch_token_test PRIVATE -Wno-maybe-uninitialized)
  endif()
  add_dependencies(watch_token_test panolocd)
endif()
