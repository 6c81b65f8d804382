# The client library (C++) and the `panoloc` command-line tool.
find_package(Boost 1.74 REQUIRED)
add_library(panoloc_client STATIC
  client.cc
  socket_client.cc
)
target_include_directories(panoloc_client PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(panoloc_client PUBLIC panoloc_proto Boost::headers Threads::Threads)
target_sources(panoloc_client PRIVATE daemon_process.cc)

# Both programs go to bin/ of the build tree, so that `panoloc demo` finds panolocd next to it.
add_executable(panoloc cli.cc demo.cc)
target_link_libraries(panoloc PRIVATE panoloc_client)
set_target_properties(panoloc PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
