pceslam_test(test_daemon_config test_config.cpp)
target_link_libraries(test_daemon_config PRIVATE pceslam::daemon nlohmann_json::nlohmann_json)

pceslam_test(test_map_service test_map_service.cpp test_status_window.cpp test_silence_watch.cpp test_pose_message.cpp
  test_start_pose.cpp test_status.cpp)
target_link_libraries(test_map_service PRIVATE pceslam::daemon)

pceslam_test(test_daemon test_daemon.cpp)
add_dependencies(test_daemon pceslamd pceslam-replay pceslam-echo pceslam-run)

pceslam_test(test_daemon_shm test_daemon_shm.cpp RESOURCE_LOCK iceoryx)
target_link_libraries(test_daemon_shm PRIVATE pceslam::transport)
add_dependencies(test_daemon_shm pceslamd pceslam-replay pceslam-echo pceslam-run)

pceslam_test(test_daemon_map test_daemon_map.cpp)
target_link_libraries(test_daemon_map PRIVATE pceslam::store pceslam::eval ${GeographicLib_LIBRARIES})
target_include_directories(test_daemon_map SYSTEM PRIVATE ${GeographicLib_INCLUDE_DIRS})
add_dependencies(test_daemon_map pceslamd pceslam-sim pceslam-echo)

# Fault drills on the live path: a network that loses, duplicates and reorders; a stopped reader.
pceslam_test(test_daemon_faults test_daemon_faults.cpp)
target_link_libraries(test_daemon_faults PRIVATE pceslam::eval)
add_dependencies(test_daemon_faults pceslamd pceslam-sim pceslam-echo)
