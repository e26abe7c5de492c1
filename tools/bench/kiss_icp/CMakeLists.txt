# kiss_icp_run and KISS-ICP's C++ library, built out of tree by build.sh only. Not part of the
# project's build (the top-level CMakeLists.txt never adds this folder) and never built by CI.
cmake_minimum_required(VERSION 3.25)
project(pceslam_kiss_icp_bench LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)

set(KISS_ICP_CPP_DIR "" CACHE PATH "KISS-ICP's cpp/kiss_icp folder (build.sh extracts it)")
if(NOT EXISTS "${KISS_ICP_CPP_DIR}/CMakeLists.txt")
  message(FATAL_ERROR "KISS_ICP_CPP_DIR='${KISS_ICP_CPP_DIR}' is not KISS-ICP's cpp/kiss_icp folder")
endif()

# Every dependency from the system (Debian packages, Sophus from build.sh's prefix), found here
# first so that a missing one stops with its package's name instead of KISS-ICP's 3rdparty/
# falling back to a download.
find_package(Eigen3 3.4 NO_MODULE)
find_package(TBB)
find_package(tsl-robin-map NO_MODULE)
find_package(Sophus NO_MODULE)
foreach(dep "Eigen3;Eigen3::Eigen;libeigen3-dev" "TBB;TBB::tbb;libtbb-dev" "tsl-robin-map;tsl::robin_map;robin-map-dev"
            "Sophus;Sophus::Sophus;libsophus-dev (Debian 13) or build.sh --sophus DIR")
  list(GET dep 0 name)
  list(GET dep 1 target)
  list(GET dep 2 package)
  if(NOT TARGET ${target})
    message(FATAL_ERROR "${name} not found: install ${package}")
  endif()
endforeach()
set(FETCHCONTENT_FULLY_DISCONNECTED ON CACHE BOOL "no downloads" FORCE)
set(USE_CCACHE OFF CACHE BOOL "" FORCE)
foreach(dep EIGEN3 SOPHUS TSL-ROBIN-MAP TBB)
  set(USE_SYSTEM_${dep} ON CACHE BOOL "" FORCE)
endforeach()
# SYSTEM: its headers are not held to our warning set. C++17 as its CMake asks; ours C++20.
set(CMAKE_CXX_STANDARD 17)
add_subdirectory("${KISS_ICP_CPP_DIR}" kiss_icp EXCLUDE_FROM_ALL SYSTEM)

include("${CMAKE_CURRENT_SOURCE_DIR}/../../../cmake/warnings.cmake")
add_executable(kiss_icp_run kiss_icp_run.cpp sweep_files.cpp)
target_link_libraries(kiss_icp_run PRIVATE kiss_icp_pipeline)
set_target_properties(kiss_icp_run PROPERTIES CXX_STANDARD 20)
pceslam_warnings(kiss_icp_run)
