# The Python client package `panoloc` for Debian's python3 with python3-protobuf: the sources of
# python/panoloc plus api_pb2.py, generated here from proto/api.proto, assembled in the build
# tree (build/python/panoloc), tested against a real panolocd, and installed with the rest.
find_package(Protobuf REQUIRED)
set(PANOLOC_PYTHON /usr/bin/python3 CACHE FILEPATH
    "The Python interpreter the Python client is tested with (Debian's, with python3-protobuf)")
set(PANOLOC_PYTHON_INSTALL_DIR lib/python3/dist-packages CACHE STRING
    "Where the Python package is installed, relative to the install prefix")

set(py_out ${CMAKE_CURRENT_BINARY_DIR}/panoloc)
file(GLOB py_sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/panoloc/*.py)
set(py_outputs)
foreach(src ${py_sources})
  get_filename_component(name ${src} NAME)
  add_custom_command(
    OUTPUT ${py_out}/${name}
    COMMAND ${CMAKE_COMMAND} -E copy_if_different ${src} ${py_out}/${name}
    DEPENDS ${src}
    VERBATIM)
  list(APPEND py_outputs ${py_out}/${name})
endforeach()
add_custom_command(
  OUTPUT ${py_out}/_proto/api_pb2.py ${py_out}/_proto/__init__.py
  COMMAND ${CMAKE_COMMAND} -E make_directory ${py_out}/_proto
  COMMAND protobuf::protoc --python_out ${py_out}/_proto -I ${PROJECT_SOURCE_DIR}/proto
          ${PROJECT_SOURCE_DIR}/proto/api.proto
  COMMAND ${CMAKE_COMMAND} -E touch ${py_out}/_proto/__init__.py
  DEPENDS ${PROJECT_SOURCE_DIR}/proto/api.proto protobuf::protoc
  COMMENT "protoc --python_out proto/api.proto"
  VERBATIM)
list(APPEND py_outputs ${py_out}/_proto/api_pb2.py ${py_out}/_proto/__init__.py)
add_custom_target(panoloc_python ALL DEPENDS ${py_outputs})

install(DIRECTORY ${py_out} DESTINATION ${PANOLOC_PYTHON_INSTALL_DIR}
        FILES_MATCHING PATTERN "*.py" PATTERN "__pycache__" EXCLUDE)
# The schemas, for clients in other languages.
install(FILES ${PROJECT_SOURCE_DIR}/proto/api.proto DESTINATION share/panoloc/proto)

if(PANOLOC_BUILD_TESTS AND TARGET panolocd)
  add_test(NAME python_client_test
           COMMAND ${PANOLOC_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/tests/client_test.py
                   --daemon $<TARGET_FILE:panolocd>)
  set_tests_properties(python_client_test PROPERTIES
                       ENVIRONMENT "PYTHONPATH=${CMAKE_CURRENT_BINARY_DIR};PYTHONDONTWRITEBYTECODE=1"
                       TIMEOUT 300 LABELS integration)
endif()
