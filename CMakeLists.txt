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
set(PCESLAM_SANITIZE "" CACHE STRING
    "Sanitizers for the whole build, as -fsanitize= takes them: address,undefined or thread (tools/test.sh's stages)")
set(PCESLAM_SHARED_DATA "${CMAKE_CURRENT_SOURCE_DIR}/../shared/data" CACHE PATH
    "Folder of real captures used by the regression tests")

include(cmake/warnings.cmake)

if(PCESLAM_SANITIZE)
  # Any report fails: UBSan does not recover, ASan and TSan stop at the first by default.
  add_compile_options(-fsanitize=${PCESLAM_SANITIZE} -fno-sanitize-recover=all -fno-omit-frame-pointer -g1)
  add_link_options(-fsanitize=${PCESLAM_SANITIZE})
endif()

find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(PCAP REQUIRED IMPORTED_TARGET libpcap)
find_package(Boost 1.74 REQUIRED)
find_package(spdlog REQUIRED)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json 3.10 REQUIRED)
find_package(PCL 1.13 REQUIRED COMPONENTS common io)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(TBB REQUIRED)
find_package(embree 3 REQUIRED)
find_package(PNG REQUIRED)
find_package(CycloneDDS REQUIRED)
pkg_check_modules(SYSTEMD REQUIRED IMPORTED_TARGET libsystemd)
list(APPEND CMAKE_MODULE_PATH /usr/share/cmake/geographiclib)
find_package(GeographicLib REQUIRED)
find_package(OpenSSL REQUIRED)
find_package(liblzf REQUIRED)  # binary_compressed PCD

add_subdirectory(settings)
add_subdirectory(drivers)
add_subdirectory(pipeline)
add_subdirectory(store)
add_subdirectory(transport)
add_subdirectory(daemon)
add_subdirectory(tools)
add_subdirectory(systemd)

if(PCESLAM_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
