# `cmake --install` rules of panoloc (docs/deploy.md): the programs, the systemd unit and the
# example configuration. Included from daemon/CMakeLists.txt; the rules are added at the end of
# the top-level directory, when every module's targets exist (panoloc-eval only when tools/ is
# built).
set(PANOLOC_SYSTEMD_UNIT_DIR "lib/systemd/system" CACHE STRING
    "Where `cmake --install` puts panolocd.service (relative to the prefix, or absolute)")

function(panoloc_install_rules)
  include(GNUInstallDirs)  # in the scope the rules are added in
  foreach(target panolocd panoloc panoloc-eval)
    if(TARGET ${target})
      install(TARGETS ${target} RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
    endif()
  endforeach()
  # The unit names the installed paths of this prefix.
  file(READ ${PROJECT_SOURCE_DIR}/deploy/panolocd.service unit)
  string(REPLACE "/usr/local/bin/" "${CMAKE_INSTALL_FULL_BINDIR}/" unit "${unit}")
  string(REPLACE "/etc/panoloc/" "${CMAKE_INSTALL_FULL_SYSCONFDIR}/panoloc/" unit "${unit}")
  string(REPLACE "/usr/local/share/doc/panoloc/" "${CMAKE_INSTALL_FULL_DOCDIR}/" unit "${unit}")
  file(WRITE ${PROJECT_BINARY_DIR}/deploy/panolocd.service "${unit}")
  install(FILES ${PROJECT_BINARY_DIR}/deploy/panolocd.service
          DESTINATION ${PANOLOC_SYSTEMD_UNIT_DIR})
  if(TARGET panoloc-eval)  # its figure script, found by panoloc-eval in ../share/panoloc
    install(FILES ${PROJECT_SOURCE_DIR}/tools/plot_eval.py DESTINATION ${CMAKE_INSTALL_DATADIR}/panoloc)
  endif()
  install(FILES ${PROJECT_SOURCE_DIR}/deploy/panolocd.conf
          DESTINATION ${CMAKE_INSTALL_SYSCONFDIR}/panoloc)
  install(FILES ${PROJECT_SOURCE_DIR}/docs/deploy.md ${PROJECT_SOURCE_DIR}/docs/daemon.md
                ${PROJECT_SOURCE_DIR}/docs/protocol.md
          DESTINATION ${CMAKE_INSTALL_DOCDIR})
endfunction()

cmake_language(DEFER DIRECTORY ${PROJECT_SOURCE_DIR} CALL panoloc_install_rules)
