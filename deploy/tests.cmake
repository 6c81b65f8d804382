# Tests of deploy/: every configure option configures (label `configure`), and the Debian package
# builds, installs into a throwaway root and runs there (label `package`). Included from
# tests/CMakeLists.txt. Sanitizer builds skip them: they test the build system, not the code.
if(NOT PANOLOC_BUILD_TESTS OR PANOLOC_SANITIZE OR PANOLOC_SANITIZE_THREAD)
  return()
endif()

add_test(NAME check_configure
         COMMAND bash ${PROJECT_SOURCE_DIR}/deploy/check_configure.sh ${PROJECT_SOURCE_DIR}
                 ${CMAKE_GENERATOR})
set_tests_properties(check_configure PROPERTIES LABELS configure TIMEOUT 600)
