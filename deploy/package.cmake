# The Debian package of panoloc (CPack's DEB generator; scripts/package.sh runs it, docs/deploy.md
# describes the package). It holds what `cmake --install` installs, with the prefix /usr:
# /usr/bin/{panolocd,panoloc,panoloc-eval}, the unit in /usr/lib/systemd/system, the conffile
# /etc/panoloc/panolocd.conf, the docs in /usr/share/doc/panoloc and the .proto files (and the
# Python client, when the tree has one) in /usr/share/panoloc. Its maintainer scripts
# (deploy/debian/) create the system user `panoloc` and /var/lib/panoloc, and enable the unit.
set(CPACK_GENERATOR DEB)
set(CPACK_PACKAGE_NAME panoloc)
set(CPACK_PACKAGE_VERSION ${PROJECT_VERSION})
set(CPACK_PACKAGE_VENDOR panoloc)
set(CPACK_PACKAGE_CONTACT "panoloc maintainers <panoloc@localhost>")
set(CPACK_PACKAGE_DESCRIPTION_SUMMARY "robot localization from the colours of the room (panolocd)")
# The extended description (CPack puts the summary above it and indents it).
set(CPACK_DEBIAN_PACKAGE_DESCRIPTION "panolocd localizes a small companion robot from the colour \
transitions it sees around it (learned spots, Monte Carlo localization) and serves the panoloc \
API over TCP. The package holds the daemon with its systemd unit, the panoloc command-line \
client, panoloc-eval, the documentation and the API's .proto files for clients in other \
languages.")
set(CPACK_DEBIAN_FILE_NAME DEB-DEFAULT)  # panoloc_VERSION_ARCH.deb
set(CPACK_DEBIAN_PACKAGE_SECTION misc)
set(CPACK_DEBIAN_PACKAGE_PRIORITY optional)
# Library dependencies from the binaries (dpkg-shlibdeps), plus what the maintainer scripts use.
set(CPACK_DEBIAN_PACKAGE_SHLIBDEPS ON)
set(CPACK_DEBIAN_PACKAGE_DEPENDS "adduser, init-system-helpers (>= 1.54~)")
# The optional Python parts: the robot bridge (share/panoloc/bridge) and panoloc-eval's figures.
set(CPACK_DEBIAN_PACKAGE_SUGGESTS "python3, python3-opencv, python3-protobuf, python3-matplotlib")
set(CPACK_DEBIAN_PACKAGE_CONTROL_EXTRA
    ${PROJECT_SOURCE_DIR}/deploy/debian/conffiles ${PROJECT_SOURCE_DIR}/deploy/debian/postinst
    ${PROJECT_SOURCE_DIR}/deploy/debian/prerm ${PROJECT_SOURCE_DIR}/deploy/debian/postrm)
set(CPACK_DEBIAN_PACKAGE_CONTROL_STRICT_PERMISSION TRUE)
# Installed with DESTDIR and the prefix /usr, whatever prefix the build tree was configured with,
# so that /etc stays /etc (deploy/install_config.cmake).
set(CPACK_SET_DESTDIR ON)
set(CPACK_INSTALL_PREFIX /usr)
set(CPACK_PACKAGING_INSTALL_PREFIX /usr)
set(CPACK_STRIP_FILES ON)
set(CPACK_OUTPUT_FILE_PREFIX "")
include(CPack)
