cmake_minimum_required(VERSION 3.25)
project(pceslam VERSION 0.1.0 LANGUAGES C CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()

option(PCESLAM_WERROR "Treat warnings as errors (on in CI)" OFF)
option(PCESLAM_BUILD_TESTS "Build the Catch2 tests" ON)
option(PCESLAM_BUILD_FUZZERS "Build the libFuzzer targets (needs clang)" OFF)
set(PCESLAM_SHARED_DATA "${CMAKE_CURRENT_SOURCE_DIR}/../shared/data" CACHE PATH
    "Folder of real captures used by the regression tests")

include(cmake/warnings.cmake)

find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(PCAP REQUIRED IMPORTED_TARGET libpcap)
find_package(Boost 1.74 REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(PCL 1.13 REQUIRED COMPONENTS common io)

add_subdirectory(drivers)
add_subdirectory(tools)

if(PCESLAM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
