add_library(panoloc_core STATIC
  alignment.cc
  appearance_model.cc
  axial_parallax.cc
  bearing_refinement.cc
  bearing_uncertainty.cc
  calibration_procedure.cc
  camera.cc
  color_calibration.cc
  drift_correction.cc
  goto_controller.cc
  heading_filter.cc
  horizon.cc
  illumination.cc
  localizer.cc
  image.cc
  mcl.cc
  multi_spot.cc
  panorama_model.cc
  parallax_bearing.cc
  scan_planner.cc
  sector_features.cc
  spot_depth.cc
  unseen_turn.cc
  view_target.cc
)
target_include_directories(panoloc_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(panoloc_core PUBLIC Eigen3::Eigen)
set_target_properties(panoloc_core PROPERTIES POSITION_INDEPENDENT_CODE ON)

panoloc_test(alignment_test LIBS panoloc_core panoloc_core_testing)
panoloc_test(appearance_model_test LIBS panoloc_core panoloc_core_testing)
panoloc_test(axial_parallax_test LIBS panoloc_core)
panoloc_test(bearing_refinement_test LIBS panoloc_core panoloc_core_testing)
panoloc_test(bearing_uncertainty_test LIBS panoloc_core panoloc_core_testing)
panoloc_test(calibration_procedure_test LIBS panoloc_core panoloc_core_testing)
panoloc_test(camera_test LIBS panoloc_core panoloc_core_testing)
panoloc_test(color_calibration_test LIBS panoloc_core panoloc_core_testing)
panoloc_test(drift_correction_test LIBS panoloc_core panoloc_core_testing)
panoloc_test(localizer_test LIBS panoloc_core panoloc_core_testing)
panoloc_test(goto_controller_test LIBS panoloc_core panoloc_core_testing)
panoloc_test(heading_filter_test LIBS panoloc_core panoloc_core_testing)
panoloc_test(mcl_test LIBS panoloc_core panoloc_core_testing)
panoloc_test(multi_spot_test LIBS panoloc_core panoloc_core_testing)
panoloc_test(panorama_model_test LIBS panoloc_core panoloc_core_testing)
panoloc_test(parallax_bearing_test LIBS panoloc_core panoloc_core_testing)
panoloc_test(scan_planner_test LIBS panoloc_core panoloc_core_testing)
panoloc_test(sector_features_test LIBS panoloc_core panoloc_core_testing)
panoloc_test(unseen_turn_test LIBS panoloc_core panoloc_core_testing)
panoloc_test(spot_depth_test LIBS panoloc_core panoloc_core_testing)
panoloc_test(view_target_test LIBS panoloc_core)

# Test fixtures shared by core's tests, benchmarks and demos.
add_library(panoloc_core_testing STATIC testing/synthetic_panorama.cc testing/textured_room.cc)
target_link_libraries(panoloc_core_testing PUBLIC panoloc_core)

if(PANOLOC_BUILD_BENCHMARKS)
  add_executable(panoloc_core_benchmark core_benchmark.cc)
  target_link_libraries(panoloc_core_benchmark PRIVATE panoloc_core panoloc_core_testing
                        benchmark::benchmark)
  add_executable(panoloc_filters_benchmark filters_benchmark.cc)
  target_link_libraries(panoloc_filters_benchmark PRIVATE panoloc_core benchmark::benchmark)
endif()

panoloc_test(illumination_test LIBS panoloc_core panoloc_core_testing TIMEOUT 600)
if(TARGET illumination_test)
  target_compile_definitions(illumination_test PRIVATE
                             PANOLOC_TESTDATA_DIR="${PROJECT_SOURCE_DIR}/testdata")
endif()
