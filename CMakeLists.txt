cmake_minimum_required(VERSION 3.20)
project(tmesh_layout VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_POSITION_INDEPENDENT_CODE ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()
list(PREPEND CMAKE_MODULE_PATH "${CMAKE_CURRENT_SOURCE_DIR}/cmake")

option(TMESH_BUILD_PYTHON "Build the pybind11 module for Blender's Python" ON)
option(TMESH_BUILD_TESTS "Build the GoogleTest suite" ON)
option(TMESH_SANITIZE "Build with AddressSanitizer, LeakSanitizer and UBSan (scripts/asan.sh)" OFF)
option(TMESH_BUILD_FUZZERS "Build libFuzzer targets from native/fuzz/ (needs clang and libclang-rt-14-dev)" OFF)

if(TMESH_SANITIZE)
  # leak is implied by address on Linux x86_64; spelled out so the intent survives other platforms.
  add_compile_options(-fsanitize=address,undefined,leak -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined,leak)
endif()

# Dependencies: Debian packages only.
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenMesh REQUIRED)  # Debian's package has no version file
find_package(OpenSubdiv REQUIRED) # cmake/FindOpenSubdiv.cmake: Debian's own config is broken
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(Threads REQUIRED)
set(CGAL_DO_NOT_WARN_ABOUT_CMAKE_BUILD_TYPE TRUE)
find_package(CGAL REQUIRED) # header-only: isotropic remeshing and its AABB tree (mesh_remesh.cpp)
find_path(CHOLMOD_INCLUDE_DIR cholmod.h PATH_SUFFIXES suitesparse REQUIRED)
find_library(CHOLMOD_LIBRARY cholmod REQUIRED)
add_library(tmesh_cholmod INTERFACE)
target_include_directories(tmesh_cholmod INTERFACE "${CHOLMOD_INCLUDE_DIR}")
target_link_libraries(tmesh_cholmod INTERFACE "${CHOLMOD_LIBRARY}")

# ---- native library: one source per pipeline stage ----
file(GLOB TMESH_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/native/src/*.cpp"
     "${CMAKE_CURRENT_SOURCE_DIR}/native/src/detail/*.cpp"
     "${CMAKE_CURRENT_SOURCE_DIR}/native/src/optimization/*.cpp"
     "${CMAKE_CURRENT_SOURCE_DIR}/native/src/parametrization/*.cpp"
     "${CMAKE_CURRENT_SOURCE_DIR}/native/src/quad_mesh/*.cpp")
# CGAL's headers want -frounding-math: only the remeshing's own object gets it, the stages keep their arithmetic.
list(FILTER TMESH_SOURCES EXCLUDE REGEX "/mesh_remesh\\.cpp$")
add_library(tmesh_remesh OBJECT native/src/mesh_remesh.cpp)
target_include_directories(tmesh_remesh PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/native/include"
                                                "${CMAKE_CURRENT_SOURCE_DIR}/native/src")
target_link_libraries(tmesh_remesh PRIVATE CGAL::CGAL Eigen3::Eigen)
target_compile_definitions(tmesh_remesh PRIVATE _USE_MATH_DEFINES)
target_compile_options(tmesh_remesh PRIVATE -Wall -Wextra -Wno-unused-parameter)
find_library(GMP_LIBRARY gmp REQUIRED)
find_library(MPFR_LIBRARY mpfr REQUIRED)
find_library(GMPXX_LIBRARY gmpxx REQUIRED)
add_library(tmesh STATIC ${TMESH_SOURCES} $<TARGET_OBJECTS:tmesh_remesh>)
target_include_directories(tmesh PUBLIC "${CMAKE_CURRENT_SOURCE_DIR}/native/include"
                                 PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/native/src")
target_link_libraries(tmesh PUBLIC Eigen3::Eigen OpenMeshCore OpenMeshTools OpenSubdiv::osdCPU
                                   nlohmann_json::nlohmann_json tmesh_cholmod Threads::Threads)
target_link_libraries(tmesh PRIVATE ${MPFR_LIBRARY} ${GMPXX_LIBRARY} ${GMP_LIBRARY})
target_compile_definitions(tmesh PUBLIC _USE_MATH_DEFINES)
target_compile_options(tmesh PRIVATE -Wall -Wextra -Wno-unused-parameter)

# ---- command-line tool ----
add_executable(tmesh_cli native/cli.cpp)
set_target_properties(tmesh_cli PROPERTIES OUTPUT_NAME tmesh)
target_link_libraries(tmesh_cli PRIVATE tmesh CLI11::CLI11)

# ---- Python module for Blender (system Python 3.11, not pyenv) ----
if(TMESH_BUILD_PYTHON)
  if(NOT Python_EXECUTABLE)
    set(Python_EXECUTABLE /usr/bin/python3)
  endif()
  find_package(Python 3.11 REQUIRED COMPONENTS Interpreter Development.Module)
  find_package(pybind11 CONFIG REQUIRED)
  pybind11_add_module(_native native/bindings.cpp)
  target_link_libraries(_native PRIVATE tmesh)
  # The add-on imports the module from its own package folder.
  set_target_properties(_native PROPERTIES LIBRARY_OUTPUT_DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}/addon/tmesh_layout")
endif()

# ---- tests ----
if(TMESH_BUILD_TESTS)
  enable_testing()
  find_package(GTest CONFIG REQUIRED)
  include(GoogleTest)
  file(GLOB TMESH_TEST_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/tests/cpp/*.cpp")
  add_executable(tmesh_tests ${TMESH_TEST_SOURCES})
  target_link_libraries(tmesh_tests PRIVATE tmesh GTest::gtest_main)
  target_include_directories(tmesh_tests PRIVATE "${CMAKE_CURRENT_SOURCE_DIR}/native/src") # detail/ helpers
  add_dependencies(tmesh_tests tmesh_cli)
  target_compile_definitions(tmesh_tests PRIVATE
    TMESH_SHARED_MESHES="${CMAKE_CURRENT_SOURCE_DIR}/../shared/meshes"
    TMESH_CLI_PATH="$<TARGET_FILE:tmesh_cli>")
  # Per-test timeout in seconds (scripts/asan.sh raises it: the sanitized build is several times slower).
  set(TMESH_TEST_TIMEOUT 600 CACHE STRING "ctest timeout of each C++ test, in seconds")
  gtest_discover_tests(tmesh_tests DISCOVERY_TIMEOUT 120 PROPERTIES TIMEOUT ${TMESH_TEST_TIMEOUT})
endif()

# ---- fuzz targets (separate command: scripts/fuzz.sh; not part of the test command) ----
if(TMESH_BUILD_FUZZERS)
  file(GLOB TMESH_FUZZ_SOURCES CONFIGURE_DEPENDS "${CMAKE_CURRENT_SOURCE_DIR}/native/fuzz/fuzz_*.cpp")
  foreach(src ${TMESH_FUZZ_SOURCES})
    get_filename_component(name "${src}" NAME_WE)
    add_executable(${name} "${src}")
    target_link_libraries(${name} PRIVATE tmesh)
    target_compile_options(${name} PRIVATE -fsanitize=fuzzer)
    target_link_options(${name} PRIVATE -fsanitize=fuzzer)
  endforeach()
endif()
