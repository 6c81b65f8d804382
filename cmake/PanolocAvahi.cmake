# Discovery (mDNS/DNS-SD through the Avahi daemon) needs libavahi-client, found with pkg-config.
# Without it panolocd is built without announcing itself and `panoloc discover` says so.
# Sets PANOLOC_HAVE_AVAHI and, when found, the target PkgConfig::AVAHI.
include_guard(GLOBAL)
set(PANOLOC_HAVE_AVAHI OFF)
find_package(PkgConfig QUIET)
if(PKG_CONFIG_FOUND)
  pkg_check_modules(AVAHI QUIET IMPORTED_TARGET GLOBAL avahi-client)
endif()
if(AVAHI_FOUND)
  set(PANOLOC_HAVE_AVAHI ON)
  message(STATUS "discovery: avahi-client ${AVAHI_VERSION} found: panolocd announces "
                 "_panoloc._tcp and `panoloc discover` browses for it")
else()
  message(STATUS "discovery: avahi-client not found (Debian: libavahi-client-dev): building "
                 "WITHOUT discovery (panolocd is not announced, `panoloc discover` says so)")
endif()
set(PANOLOC_HAVE_AVAHI ${PANOLOC_HAVE_AVAHI} CACHE INTERNAL "libavahi-client found")
