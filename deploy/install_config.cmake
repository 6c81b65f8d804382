# Install-time part of deploy/install.cmake: the systemd unit and /etc/panoloc/panolocd.conf,
# placed by the prefix of this install (CMAKE_INSTALL_PREFIX here is `--prefix` when given) and
# DESTDIR. Set by the caller: PANOLOC_SOURCE_DIR, PANOLOC_BINARY_DIR, PANOLOC_CONFIGURED_PREFIX,
# PANOLOC_BINDIR, PANOLOC_SYSCONFDIR, PANOLOC_DOCDIR, PANOLOC_UNITDIR (as configured).
set(prefix "${CMAKE_INSTALL_PREFIX}")
# A prefix other than the configured one is a staging root, unless it is a system prefix.
set(staging OFF)
if(NOT prefix STREQUAL PANOLOC_CONFIGURED_PREFIX AND NOT prefix MATCHES "^/(usr(/local)?)?/?$")
  set(staging ON)
endif()

# The full path of an install directory, as GNUInstallDirs resolves it for this prefix.
function(panoloc_full_dir out dir kind)
  if(IS_ABSOLUTE "${dir}")
    if(staging)
      set(dir "${prefix}${dir}")
    endif()
  elseif(kind STREQUAL "SYSCONFDIR" AND prefix MATCHES "^/(usr)?/?$")
    set(dir "/${dir}")  # GNU: prefix /usr has its configuration in /etc
  else()
    set(dir "${prefix}/${dir}")
  endif()
  string(REGEX REPLACE "//+" "/" dir "${dir}")
  set(${out} "${dir}" PARENT_SCOPE)
endfunction()
panoloc_full_dir(bindir "${PANOLOC_BINDIR}" BINDIR)
panoloc_full_dir(sysconfdir "${PANOLOC_SYSCONFDIR}" SYSCONFDIR)
panoloc_full_dir(docdir "${PANOLOC_DOCDIR}" DOCDIR)
panoloc_full_dir(datadir "${PANOLOC_DATADIR}" DATADIR)
panoloc_full_dir(unitdir "${PANOLOC_UNITDIR}" UNITDIR)
if(staging AND (IS_ABSOLUTE "${PANOLOC_SYSCONFDIR}" OR IS_ABSOLUTE "${PANOLOC_UNITDIR}"))
  message(STATUS "Staging prefix ${prefix}: absolute directories go under it "
                 "(configuration in ${sysconfdir})")
endif()

# The units (the daemon's and the reference robot bridge's) name the installed paths of this
# prefix. One generated file per destination, so that two installs at once do not share it.
string(MD5 key "$ENV{DESTDIR}${prefix}")
foreach(name panolocd.service panoloc-bridge.service)
  file(READ "${PANOLOC_SOURCE_DIR}/deploy/${name}" unit)
  string(REPLACE "/usr/local/bin/" "${bindir}/" unit "${unit}")
  string(REPLACE "/etc/panoloc/" "${sysconfdir}/panoloc/" unit "${unit}")
  string(REPLACE "/usr/local/share/doc/panoloc/" "${docdir}/" unit "${unit}")
  string(REPLACE "/usr/local/share/panoloc/" "${datadir}/panoloc/" unit "${unit}")
  set(generated "${PANOLOC_BINARY_DIR}/deploy/install/${key}/${name}")
  file(WRITE "${generated}" "${unit}")
  file(INSTALL DESTINATION "${unitdir}" TYPE FILE
       PERMISSIONS OWNER_READ OWNER_WRITE GROUP_READ WORLD_READ FILES "${generated}")
endforeach()

# The configuration: installed when absent, never overwritten.
set(conf "$ENV{DESTDIR}${sysconfdir}/panoloc/panolocd.conf")
if(EXISTS "${conf}")
  message(STATUS "Keeping: ${conf} (the example of this version is "
                 "share/panoloc/panolocd.conf.example)")
else()
  file(INSTALL DESTINATION "${sysconfdir}/panoloc" TYPE FILE
       PERMISSIONS OWNER_READ OWNER_WRITE GROUP_READ WORLD_READ
       FILES "${PANOLOC_SOURCE_DIR}/deploy/panolocd.conf")
endif()
