# Builds the MuJoCo engine plugin orthosim.pneumatic (actuator/src/pneumatic.c) for scikit-build-core.
#
# MuJoCo's headers and libmujoco.so come from the `mujoco-core` wheel that pyproject.toml lists in
# build-system.requires, so the plugin is compiled and linked against exactly the MuJoCo version that
# pip installs beside it. The library goes into the wheel at orthosim/actuator/ with an rpath to the
# mujoco package (`$ORIGIN/../../mujoco`), and a small build-info file beside it records the MuJoCo
# version compiled against; orthosim.actuator._registration refuses to load on a mismatch.
cmake_minimum_required(VERSION 3.21)
project(orthosim_pneumatic LANGUAGES C)

set(CMAKE_C_STANDARD 11)
set(CMAKE_C_STANDARD_REQUIRED ON)
set(CMAKE_C_EXTENSIONS OFF)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

# scikit-build-core passes the build Python (the isolated build environment's interpreter).
find_package(Python COMPONENTS Interpreter REQUIRED)

# Locate the mujoco package without importing it (importing would run its plugin entry points).
execute_process(
  COMMAND "${Python_EXECUTABLE}" -c
          "import importlib.util as u; s = u.find_spec('mujoco'); print(s.submodule_search_locations[0] if s else '')"
  OUTPUT_VARIABLE MUJOCO_PACKAGE_DIR
  OUTPUT_STRIP_TRAILING_WHITESPACE
  RESULT_VARIABLE _mujoco_find_result)
if(NOT _mujoco_find_result EQUAL 0 OR MUJOCO_PACKAGE_DIR STREQUAL "")
  message(FATAL_ERROR "orthosim: the 'mujoco' package (from mujoco-core) is not importable by "
                      "${Python_EXECUTABLE}; it is a build requirement in pyproject.toml.")
endif()

set(MUJOCO_INCLUDE_DIR "${MUJOCO_PACKAGE_DIR}/include")
if(NOT EXISTS "${MUJOCO_INCLUDE_DIR}/mujoco/mujoco.h")
  message(FATAL_ERROR "orthosim: no mujoco/mujoco.h under ${MUJOCO_INCLUDE_DIR}")
endif()

# The MuJoCo version the plugin is compiled against, from the header.
file(STRINGS "${MUJOCO_INCLUDE_DIR}/mujoco/mujoco.h" _mj_version_line
     REGEX "^#define mjVERSION_HEADER [0-9]+")
string(REGEX MATCH "[0-9]+$" MUJOCO_VERSION_HEADER "${_mj_version_line}")
if(MUJOCO_VERSION_HEADER STREQUAL "")
  message(FATAL_ERROR "orthosim: could not read mjVERSION_HEADER from mujoco.h")
endif()
math(EXPR _mj_major "${MUJOCO_VERSION_HEADER} / 1000000")
math(EXPR _mj_minor "(${MUJOCO_VERSION_HEADER} / 1000) % 1000")
math(EXPR _mj_patch "${MUJOCO_VERSION_HEADER} % 1000")
set(MUJOCO_VERSION_STRING "${_mj_major}.${_mj_minor}.${_mj_patch}")

file(GLOB MUJOCO_LIBRARY LIST_DIRECTORIES false
     "${MUJOCO_PACKAGE_DIR}/libmujoco.so.${MUJOCO_VERSION_STRING}"
     "${MUJOCO_PACKAGE_DIR}/libmujoco.so.*"
     "${MUJOCO_PACKAGE_DIR}/libmujoco.*.dylib"
     "${MUJOCO_PACKAGE_DIR}/mujoco.lib")
list(GET MUJOCO_LIBRARY 0 MUJOCO_LIBRARY)
if(NOT MUJOCO_LIBRARY)
  message(FATAL_ERROR "orthosim: no MuJoCo library in ${MUJOCO_PACKAGE_DIR}")
endif()
message(STATUS "orthosim: MuJoCo ${MUJOCO_VERSION_STRING}: ${MUJOCO_LIBRARY}")

add_library(mujoco_shared SHARED IMPORTED)
set_target_properties(mujoco_shared PROPERTIES
  IMPORTED_LOCATION "${MUJOCO_LIBRARY}"
  IMPORTED_NO_SONAME FALSE
  INTERFACE_INCLUDE_DIRECTORIES "${MUJOCO_INCLUDE_DIR}")

add_library(orthosim_pneumatic MODULE actuator/src/pneumatic.c)
target_link_libraries(orthosim_pneumatic PRIVATE mujoco_shared m)
target_compile_options(orthosim_pneumatic PRIVATE -Wall -Wextra -Werror=implicit-function-declaration)
if(APPLE)
  set(_rpath "@loader_path/../../mujoco")
else()
  set(_rpath "$ORIGIN/../../mujoco")
  # fail at link time, not at load time, on a symbol missing from libmujoco
  target_link_options(orthosim_pneumatic PRIVATE "LINKER:--no-undefined")
endif()
set_target_properties(orthosim_pneumatic PROPERTIES
  PREFIX "lib"
  C_VISIBILITY_PRESET hidden
  INSTALL_RPATH "${_rpath}"
  BUILD_RPATH "${MUJOCO_PACKAGE_DIR}")

# Build info beside the library: read by orthosim.actuator._registration before loading.
set(_build_info "${CMAKE_CURRENT_BINARY_DIR}/pneumatic_build.json")
file(GENERATE OUTPUT "${_build_info}" CONTENT
"{
  \"plugin\": \"orthosim.pneumatic\",
  \"library\": \"$<TARGET_FILE_NAME:orthosim_pneumatic>\",
  \"mujoco_version\": \"${MUJOCO_VERSION_STRING}\",
  \"mujoco_version_header\": ${MUJOCO_VERSION_HEADER}
}
")

set(ORTHOSIM_ACTUATOR_DEST "${SKBUILD_PROJECT_NAME}/actuator")
if(NOT SKBUILD_PROJECT_NAME)
  set(ORTHOSIM_ACTUATOR_DEST "orthosim/actuator")
endif()
install(TARGETS orthosim_pneumatic LIBRARY DESTINATION "${ORTHOSIM_ACTUATOR_DEST}")
install(FILES "${_build_info}" DESTINATION "${ORTHOSIM_ACTUATOR_DEST}")
