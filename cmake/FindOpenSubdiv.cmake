# Finds OpenSubdiv's CPU library (Debian's libosd-dev ships a broken OpenSubdivConfig.cmake that
# references a static libosdCPU.a the package does not contain, so we locate the pieces ourselves).
# Defines OpenSubdiv_FOUND, OpenSubdiv_VERSION and the imported target OpenSubdiv::osdCPU.
find_path(OpenSubdiv_INCLUDE_DIR opensubdiv/far/topologyRefiner.h)
find_library(OpenSubdiv_CPU_LIBRARY NAMES osdCPU)
if(OpenSubdiv_INCLUDE_DIR AND EXISTS "${OpenSubdiv_INCLUDE_DIR}/opensubdiv/version.h")
  file(STRINGS "${OpenSubdiv_INCLUDE_DIR}/opensubdiv/version.h" _osd_version_line
       REGEX "^#define OPENSUBDIV_VERSION_NUMBER [0-9]+")
  string(REGEX REPLACE ".* ([0-9]+)$" "\\1" _osd_number "${_osd_version_line}")
  if(_osd_number)
    math(EXPR _osd_major "${_osd_number} / 10000")
    math(EXPR _osd_minor "(${_osd_number} / 100) % 100")
    math(EXPR _osd_patch "${_osd_number} % 100")
    set(OpenSubdiv_VERSION "${_osd_major}.${_osd_minor}.${_osd_patch}")
  endif()
endif()
include(FindPackageHandleStandardArgs)
find_package_handle_standard_args(OpenSubdiv REQUIRED_VARS OpenSubdiv_CPU_LIBRARY OpenSubdiv_INCLUDE_DIR
                                  VERSION_VAR OpenSubdiv_VERSION)
if(OpenSubdiv_FOUND AND NOT TARGET OpenSubdiv::osdCPU)
  add_library(OpenSubdiv::osdCPU SHARED IMPORTED)
  set_target_properties(OpenSubdiv::osdCPU PROPERTIES IMPORTED_LOCATION "${OpenSubdiv_CPU_LIBRARY}"
                                                      INTERFACE_INCLUDE_DIRECTORIES "${OpenSubdiv_INCLUDE_DIR}")
endif()
mark_as_advanced(OpenSubdiv_INCLUDE_DIR OpenSubdiv_CPU_LIBRARY)
