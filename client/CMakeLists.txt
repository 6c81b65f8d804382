# The client library (C++) and the `panoloc` command-line tool.
find_package(Boost 1.74 REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(OpenSSL 3 REQUIRED)
# Certificate fingerprints (SHA-256), shared by the daemon and the clients that pin them.
add_library(panoloc_fingerprint STATIC fingerprint.cc)
target_include_directories(panoloc_fingerprint PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(panoloc_fingerprint PUBLIC OpenSSL::Crypto)
# API messages as JSON (the CLI's --json and the daemon's web gateway).
add_library(panoloc_json STATIC json.cc)
target_include_directories(panoloc_json PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(panoloc_json PUBLIC panoloc_proto nlohmann_json::nlohmann_json)
add_library(panoloc_client STATIC
  client.cc
  socket_client.cc
)
target_include_directories(panoloc_client PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(panoloc_client PUBLIC panoloc_proto panoloc_json Boost::headers
                      Threads::Threads panoloc_fingerprint OpenSSL::SSL OpenSSL::Crypto)
target_sources(panoloc_client PRIVATE daemon_process.cc)

# Finding daemons on the network (`panoloc discover`; the TXT record panolocd announces).
include(PanolocAvahi)
add_library(panoloc_discover STATIC discover.cc)
target_include_directories(panoloc_discover PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(panoloc_discover PUBLIC nlohmann_json::nlohmann_json)
if(PANOLOC_HAVE_AVAHI)
  target_compile_definitions(panoloc_discover PRIVATE PANOLOC_HAVE_AVAHI)
  target_link_libraries(panoloc_discover PRIVATE PkgConfig::AVAHI)
endif()
panoloc_test(discover_test LIBS panoloc_discover)

# Both programs go to bin/ of the build tree, so that `panoloc demo` finds panolocd next to it.
add_executable(panoloc cli.cc demo.cc discover_cli.cc)
target_link_libraries(panoloc PRIVATE panoloc_client panoloc_discover)
set_target_properties(panoloc PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)

# The Python client (python/), built and tested beside the C++ one.
add_subdirectory(${PROJECT_SOURCE_DIR}/python ${PROJECT_BINARY_DIR}/python)
