# `cmake --install` rules of panoloc (docs/deploy.md): the programs, the systemd unit, the example
# configuration, the docs and the API's .proto files. Included from daemon/CMakeLists.txt; the
# rules are added at the end of the top-level directory, when every module's targets exist
# (panoloc-eval only when tools/ is built). deploy/package.cmake makes the Debian package of them.
#
# The unit and the configuration are installed by deploy/install_config.cmake at install time,
# so that they follow the prefix given then (`cmake --install build --prefix P`) and DESTDIR:
# - the unit names the installed paths (bin, etc, doc) of that prefix;
# - an existing panolocd.conf is never overwritten (the example also goes to
#   share/panoloc/panolocd.conf.example);
# - a staging prefix (`--prefix /tmp/stage`, any prefix other than the configured one, /usr and
#   /usr/local) also stages absolute directories such as -DCMAKE_INSTALL_SYSCONFDIR=/etc: they go
#   under the staging prefix (/tmp/stage/etc/panoloc), never to the real /etc.
set(PANOLOC_SYSTEMD_UNIT_DIR "lib/systemd/system" CACHE STRING
    "Where `cmake --install` puts panolocd.service (relative to the prefix, or absolute)")

function(panoloc_install_rules)
  include(GNUInstallDirs)  # in the scope the rules are added in
  foreach(target panolocd panoloc panoloc-eval panoloc-simbot)
    if(TARGET ${target})
      install(TARGETS ${target} RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
    endif()
  endforeach()
  if(TARGET panoloc-eval)  # its figure script, found by panoloc-eval in ../share/panoloc
    install(FILES ${PROJECT_SOURCE_DIR}/tools/plot_eval.py DESTINATION ${CMAKE_INSTALL_DATADIR}/panoloc)
  endif()
  # Every page of docs/, so that the links between them work where they are installed.
  file(GLOB docs CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/docs/*.md)
  install(FILES ${docs} DESTINATION ${CMAKE_INSTALL_DOCDIR})
  if(IS_DIRECTORY ${PROJECT_SOURCE_DIR}/docs/img)
    install(DIRECTORY ${PROJECT_SOURCE_DIR}/docs/img DESTINATION ${CMAKE_INSTALL_DOCDIR})
  endif()
  # The API's schemas, for clients in other languages (docs/protocol.md).
  file(GLOB protos CONFIGURE_DEPENDS ${PROJECT_SOURCE_DIR}/proto/*.proto)
  install(FILES ${protos} DESTINATION ${CMAKE_INSTALL_DATADIR}/panoloc/proto)
  # The Python client, when the tree has one.
  if(IS_DIRECTORY ${PROJECT_SOURCE_DIR}/python)
    install(DIRECTORY ${PROJECT_SOURCE_DIR}/python/ DESTINATION ${CMAKE_INSTALL_DATADIR}/panoloc/python
            PATTERN "__pycache__" EXCLUDE PATTERN "*.pyc" EXCLUDE)
  endif()
  install(FILES ${PROJECT_SOURCE_DIR}/deploy/panolocd.conf DESTINATION ${CMAKE_INSTALL_DATADIR}/panoloc
          RENAME panolocd.conf.example)
  install(CODE "
    set(PANOLOC_SOURCE_DIR \"${PROJECT_SOURCE_DIR}\")
    set(PANOLOC_BINARY_DIR \"${PROJECT_BINARY_DIR}\")
    set(PANOLOC_CONFIGURED_PREFIX \"${CMAKE_INSTALL_PREFIX}\")
    set(PANOLOC_BINDIR \"${CMAKE_INSTALL_BINDIR}\")
    set(PANOLOC_SYSCONFDIR \"${CMAKE_INSTALL_SYSCONFDIR}\")
    set(PANOLOC_DOCDIR \"${CMAKE_INSTALL_DOCDIR}\")
    set(PANOLOC_DATADIR \"${CMAKE_INSTALL_DATADIR}\")
    set(PANOLOC_UNITDIR \"${PANOLOC_SYSTEMD_UNIT_DIR}\")
    include(\"${PROJECT_SOURCE_DIR}/deploy/install_config.cmake\")")
endfunction()

cmake_language(DEFER DIRECTORY ${PROJECT_SOURCE_DIR} CALL panoloc_install_rules)

include(${PROJECT_SOURCE_DIR}/deploy/package.cmake)
