# Two roles. Inside the main build: registers the ctest test that builds this folder with clang
# and runs run.sh (earlier findings, then each fuzzer for 60 s). As its own project (run.sh):
# builds the libFuzzer targets: fuzz_decoders (data and position packets, NMEA, the assembler,
# pcap link layers), fuzz_config (pceslamd's YAML), fuzz_map (tile and sweep PCD files, the map
# index).
if(NOT CMAKE_SOURCE_DIR STREQUAL CMAKE_CURRENT_SOURCE_DIR)
  find_program(PCESLAM_CLANG NAMES clang++-14 clang++)
  if(PCESLAM_CLANG)
    add_test(NAME fuzz_targets_60s
             COMMAND ${CMAKE_CURRENT_SOURCE_DIR}/run.sh ${CMAKE_BINARY_DIR}/fuzz 60)
    set_tests_properties(fuzz_targets_60s PROPERTIES TIMEOUT 600 RUN_SERIAL TRUE)
  else()
    message(WARNING "clang++ not found: the fuzz test is not registered (tools/install-deps.sh installs clang-14)")
  endif()
  return()
endif()

cmake_minimum_required(VERSION 3.25)
project(pceslam_fuzz LANGUAGES C CXX)  # C: PCL's VTK looks for MPI's C target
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

find_package(yaml-cpp REQUIRED)
set(pipeline ${CMAKE_CURRENT_SOURCE_DIR}/../../pipeline)
set(daemon ${CMAKE_CURRENT_SOURCE_DIR}/../../daemon)
set(settings ${CMAKE_CURRENT_SOURCE_DIR}/../../settings)
# The configuration engine's own sources (its YAML reader is what is fuzzed), with the keys of the
# daemon and the pipeline.
add_executable(fuzz_config fuzz_config.cpp ${daemon}/src/config.cpp ${pipeline}/src/config.cpp ${settings}/src/table.cpp
  ${settings}/src/yaml.cpp)
target_include_directories(fuzz_config PRIVATE ${daemon}/include ${pipeline}/include ${settings}/include
  ${CMAKE_CURRENT_SOURCE_DIR}/../../transport/include)
set(store ${CMAKE_CURRENT_SOURCE_DIR}/../../store)
target_link_libraries(fuzz_config PRIVATE fuzz_drivers yaml-cpp)
target_link_options(fuzz_config PRIVATE -fsanitize=fuzzer)

# What is read from disk: tiles, sweeps (PCD through Debian's PCL, not instrumented) and the index.
find_package(PCL 1.13 REQUIRED COMPONENTS common io)
find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(OpenSSL REQUIRED)
find_package(liblzf REQUIRED)
add_executable(fuzz_map fuzz_map.cpp ${store}/src/tile_store.cpp ${store}/src/tile_pcd.cpp ${pipeline}/src/tiles.cpp ${pipeline}/src/voxels.cpp
  ${drivers}/src/files.cpp ${drivers}/src/pcd.cpp ${drivers}/src/pcd_io.cpp ${drivers}/src/kitti_source.cpp)
target_include_directories(fuzz_map PRIVATE ${store}/include ${pipeline}/include ${settings}/include)
target_include_directories(fuzz_map SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_link_libraries(fuzz_map PRIVATE fuzz_drivers Eigen3::Eigen ${PCL_IO_LIBRARIES} ${PCL_COMMON_LIBRARIES} OpenSSL::Crypto liblzf::liblzf)
target_link_options(fuzz_map PRIVATE -fsanitize=fuzzer)

add_executable(fuzz_seeds fuzz_seeds.cpp)
target_link_libraries(fuzz_seeds PRIVATE fuzz_drivers)
