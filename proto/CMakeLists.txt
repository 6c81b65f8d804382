# Every schema of panoloc, compiled into one library. Each .proto in this folder is picked up;
# generated headers are included as "proto/<name>.pb.h".
find_package(Protobuf REQUIRED)
file(GLOB PANOLOC_PROTOS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.proto)
add_library(panoloc_proto STATIC ${PANOLOC_PROTOS})
protobuf_generate(TARGET panoloc_proto LANGUAGE cpp
                  IMPORT_DIRS ${PROJECT_SOURCE_DIR}
                  PROTOC_OUT_DIR ${PROJECT_BINARY_DIR})
target_include_directories(panoloc_proto PUBLIC ${PROJECT_BINARY_DIR} ${Protobuf_INCLUDE_DIRS})
target_link_libraries(panoloc_proto PUBLIC protobuf::libprotobuf)
set_target_properties(panoloc_proto PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_compile_options(panoloc_proto PRIVATE -Wno-unused-parameter)
