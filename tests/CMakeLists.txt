find_package(Catch2 2.13 REQUIRED)
include(Catch)

# Child processes and the iceoryx lock, for tests and for the test helper programs.
add_library(pceslam_test_child STATIC support/child.cpp)
target_include_directories(pceslam_test_child PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
pceslam_warnings(pceslam_test_child)

add_library(pceslam_test_main STATIC support/main.cpp support/support.cpp support/small_disk.cpp)
target_include_directories(pceslam_test_main PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(pceslam_test_main PUBLIC Catch2::Catch2 pceslam::drivers pceslam::store pceslam_test_child)
target_compile_definitions(pceslam_test_main PUBLIC
  PCESLAM_SHARED_DATA="${PCESLAM_SHARED_DATA}"
  PCESLAM_BINARY_DIR="${CMAKE_BINARY_DIR}"
  PCESLAM_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
pceslam_warnings(pceslam_test_main)

# Seconds a test case may take; the sanitizer builds (tools/sanitize.sh) run 5-10 times slower.
set(PCESLAM_TEST_TIMEOUT 300 CACHE STRING "ctest timeout of each test case, seconds")

# pceslam_test(name sources... [RESOURCE_LOCK lock]): a Catch2 binary, each test case one ctest
# test; tests holding the same lock never run at once (e.g. "iceoryx": one RouDi per host).
function(pceslam_test name)
  cmake_parse_arguments(T "" "RESOURCE_LOCK" "" ${ARGN})
  add_executable(${name} ${T_UNPARSED_ARGUMENTS})
  target_link_libraries(${name} PRIVATE pceslam_test_main nlohmann_json::nlohmann_json)
  pceslam_warnings(${name})
  set(props TIMEOUT ${PCESLAM_TEST_TIMEOUT})
  if(T_RESOURCE_LOCK)
    list(APPEND props RESOURCE_LOCK ${T_RESOURCE_LOCK})
  endif()
  # -w NoTests: an entry that matches no case fails (a name with a ";" splits in two that match none).
  catch_discover_tests(${name} TEST_PREFIX "${name}:" EXTRA_ARGS -w NoTests PROPERTIES ${props})
endfunction()

pceslam_test(test_drivers_unit
  unit/test_nmea.cpp
  unit/test_data_packet.cpp
  unit/test_position_packet.cpp
  unit/test_time_resolver.cpp
  unit/test_sweep_assembler.cpp
  unit/test_pcap_source.cpp
  unit/test_spsc_queue.cpp
  unit/test_sweep_files.cpp
  unit/test_pcd.cpp
  unit/test_bad_input.cpp
  unit/test_capture_edit.cpp)
# test_pcd compares with PCL's own reader and writer.
target_include_directories(test_drivers_unit SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_link_libraries(test_drivers_unit PRIVATE ${PCL_IO_LIBRARIES} ${PCL_COMMON_LIBRARIES})
pceslam_test(test_drivers_regression
  regression/test_veloview.cpp
  regression/test_captures.cpp
  regression/test_nebula_dual.cpp
  regression/test_kitti.cpp)
pceslam_test(test_drivers_integration
  integration/test_udp_live.cpp
  integration/test_decode_cli.cpp)
add_dependencies(test_drivers_integration pceslam-decode)

add_subdirectory(fuzz)

pceslam_test(test_sim
  sim/test_sim_model.cpp
  sim/test_sim_drive.cpp
  sim/test_sim_cli.cpp
  sim/test_sim_world_seed.cpp
  sim/test_sim_motion.cpp
  sim/test_sim_calibration.cpp)
target_link_libraries(test_sim PRIVATE pceslam::sim ${GeographicLib_LIBRARIES})
target_include_directories(test_sim SYSTEM PRIVATE ${GeographicLib_INCLUDE_DIRS})
add_dependencies(test_sim pceslam-sim)

pceslam_test(test_pipeline
  pipeline/test_pipeline_unit.cpp
  pipeline/test_backend.cpp
  pipeline/test_eval.cpp
  pipeline/test_geo.cpp
  pipeline/test_loop_closure.cpp
  pipeline/test_place_descriptor.cpp
  pipeline/test_tiles.cpp)
target_link_libraries(test_pipeline PRIVATE pceslam::pipeline pceslam::eval pceslam::sim)
pceslam_test(test_pipeline_accuracy
  pipeline/test_pipeline_accuracy.cpp)
target_link_libraries(test_pipeline_accuracy PRIVATE pceslam::pipeline pceslam::eval pceslam::sim pceslam::feed)
add_dependencies(test_pipeline_accuracy pceslam-run)
# The map on disk, and drives through the local map with the store behind it.
pceslam_test(test_store store/test_tiles.cpp store/test_correct.cpp)
target_link_libraries(test_store PRIVATE pceslam::store)
add_subdirectory(transport)
add_subdirectory(daemon)
add_subdirectory(replay)

pceslam_test(test_map_cli map/test_map_cli.cpp)
target_link_libraries(test_map_cli PRIVATE pceslam::store)
add_dependencies(test_map_cli pceslam-map)

# The configuration engine on a config of its own.
pceslam_test(test_settings settings/test_table.cpp)
target_link_libraries(test_settings PRIVATE pceslam::settings)
