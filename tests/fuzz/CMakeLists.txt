# Two roles. Inside the main build: registers the ctest test that builds this folder with clang
# and runs the fuzzer for 60 s. As its own project (run.sh): builds the libFuzzer targets.
if(NOT CMAKE_SOURCE_DIR STREQUAL CMAKE_CURRENT_SOURCE_DIR)
  find_program(PCESLAM_CLANG NAMES clang++-14 clang++)
  if(PCESLAM_CLANG)
    add_test(NAME fuzz_decoders_60s
             COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/run.sh ${CMAKE_BINARY_DIR}/fuzz 60)
    set_tests_properties(fuzz_decoders_60s PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)
  else()
    message(WARNING "clang++ not found: the fuzz test is not registered (tools/install-deps.sh installs clang-14)")
  endif()
  return()
endif()

cmake_minimum_required(VERSION 3.25)
project(pceslam_fuzz LANGUAGES CXX)
set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
find_package(PkgConfig REQUIRED)
pkg_check_modules(PCAP REQUIRED IMPORTED_TARGET libpcap)
find_package(Boost 1.74 REQUIRED)

set(drivers ${CMAKE_CURRENT_SOURCE_DIR}/../../drivers)
add_library(fuzz_drivers STATIC
  ${drivers}/src/counters.cpp ${drivers}/src/data_packet.cpp ${drivers}/src/nmea.cpp
  ${drivers}/src/packet_writer.cpp ${drivers}/src/pcap_source.cpp ${drivers}/src/position_packet.cpp
  ${drivers}/src/sensor_model.cpp ${drivers}/src/sweep_assembler.cpp ${drivers}/src/time_resolver.cpp)
target_include_directories(fuzz_drivers PUBLIC ${drivers}/include)
target_link_libraries(fuzz_drivers PUBLIC PkgConfig::PCAP Boost::headers)
set(san -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer -g -O1)
target_compile_options(fuzz_drivers PUBLIC ${san} -fsanitize=fuzzer-no-link)
target_link_options(fuzz_drivers PUBLIC -fsanitize=address,undefined)

add_executable(fuzz_decoders fuzz_decoders.cpp)
target_link_libraries(fuzz_decoders PRIVATE fuzz_drivers)
target_link_options(fuzz_decoders PRIVATE -fsanitize=fuzzer)

add_executable(fuzz_seeds fuzz_seeds.cpp)
target_link_libraries(fuzz_seeds PRIVATE fuzz_drivers)
