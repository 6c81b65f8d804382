# Every schema of panoloc, compiled into one library. Each .proto in this folder is picked up;
# protoc runs from the project root, so generated headers are "proto/<name>.pb.h" and protos
# import each other as "proto/<name>.proto".
find_package(Protobuf REQUIRED)
file(GLOB PANOLOC_PROTOS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.proto)
set(PANOLOC_PROTO_SRCS)
foreach(proto ${PANOLOC_PROTOS})
  get_filename_component(name ${proto} NAME_WE)
  set(out ${PROJECT_BINARY_DIR}/proto/${name}.pb.cc ${PROJECT_BINARY_DIR}/proto/${name}.pb.h)
  add_custom_command(
    OUTPUT ${out}
    COMMAND protobuf::protoc --cpp_out ${PROJECT_BINARY_DIR} -I ${PROJECT_SOURCE_DIR} ${proto}
    DEPENDS ${PANOLOC_PROTOS} protobuf::protoc
    COMMENT "protoc proto/${name}.proto"
    VERBATIM)
  list(APPEND PANOLOC_PROTO_SRCS ${out})
endforeach()
# framing.cc: the length-prefixed envelope codec both the daemon and the client speak.
add_library(panoloc_proto STATIC ${PANOLOC_PROTO_SRCS} framing.cc)
target_include_directories(panoloc_proto PUBLIC ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR}
                           ${Protobuf_INCLUDE_DIRS})
target_link_libraries(panoloc_proto PUBLIC protobuf::libprotobuf)
set_target_properties(panoloc_proto PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_compile_options(panoloc_proto PRIVATE -Wno-unused-parameter)

panoloc_test(framing_test LIBS panoloc_proto)
