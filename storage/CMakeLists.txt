find_package(SQLite3 REQUIRED)

add_library(panoloc_storage STATIC
  conversions.cc
  internal/crc32.cc
  internal/file_util.cc
  internal/sqlite.cc
  model_store.cc
  records.cc
  spot_file.cc
  status.cc
)
target_include_directories(panoloc_storage PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(panoloc_storage PUBLIC panoloc_core panoloc_proto PRIVATE SQLite::SQLite3)
set_target_properties(panoloc_storage PROPERTIES POSITION_INDEPENDENT_CODE ON)

panoloc_test(conversions_test LIBS panoloc_storage)
panoloc_test(spot_file_test LIBS panoloc_storage)
panoloc_test(model_store_test LIBS panoloc_storage SQLite::SQLite3)
