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

if(TARGET panolocd AND TARGET panoloc)
  add_test(NAME package_deb
           COMMAND bash ${PROJECT_SOURCE_DIR}/deploy/test_package.sh ${PROJECT_BINARY_DIR})
  set_tests_properties(package_deb PROPERTIES LABELS package TIMEOUT 300
                       RESOURCE_LOCK panoloc_install)
endif()
if(TARGET panolocd)
  add_test(NAME install_staging
           COMMAND bash ${PROJECT_SOURCE_DIR}/deploy/test_install.sh ${PROJECT_BINARY_DIR})
  set_tests_properties(install_staging PROPERTIES LABELS package TIMEOUT 120
                       RESOURCE_LOCK panoloc_install)
endif()
