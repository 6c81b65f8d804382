add_executable(panorama_demo panorama_demo.cc)
target_link_libraries(panorama_demo PRIVATE panoloc_core panoloc_core_testing)

# The panorama manifest's parser alone (text in, rows out), for panoset and its fuzz target.
if(TARGET panoloc_sim)
  add_library(panoloc_panorama_manifest STATIC eval/panorama_manifest.cc)
  target_link_libraries(panoloc_panorama_manifest PUBLIC panoloc_sim)
endif()

if(TARGET panoloc_sim AND TARGET panoloc_daemon)
  find_package(nlohmann_json 3 REQUIRED)
  add_library(panoloc_eval_lib STATIC eval/runner.cc eval/experiments.cc eval/panoset.cc
              eval/engine_return.cc)
  target_link_libraries(panoloc_eval_lib PUBLIC panoloc_core panoloc_sim panoloc_daemon
                        panoloc_panorama_manifest nlohmann_json::nlohmann_json)
  add_executable(panoloc-eval panoloc_eval.cc)
  target_link_libraries(panoloc-eval PRIVATE panoloc_eval_lib)
  # The plotting script sits next to the binary.
  configure_file(plot_eval.py ${CMAKE_CURRENT_BINARY_DIR}/plot_eval.py COPYONLY)
  panoloc_test(experiments_test LIBS panoloc_eval_lib)
  panoloc_test(panoset_test LIBS panoloc_eval_lib TIMEOUT 600)
  if(TARGET panoset_test)
    target_compile_definitions(panoset_test PRIVATE
                               PANOLOC_TESTDATA_DIR="${PROJECT_SOURCE_DIR}/testdata")
  endif()
endif()

# The fake robot as a separate process on the robot link (docs/robots.md).
if(TARGET panoloc_daemon)
  find_package(Boost 1.74 REQUIRED COMPONENTS program_options)
  add_executable(panoloc-simbot simbot.cc)
  target_link_libraries(panoloc-simbot PRIVATE panoloc_daemon Boost::program_options)
  set_target_properties(panoloc-simbot PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${PROJECT_BINARY_DIR}/bin)
endif()
