add_library(pceslam_daemon STATIC
  src/config.cpp
  src/daemon.cpp
  src/georeference.cpp
  src/logging.cpp
  src/map_correction.cpp
  src/map_publication.cpp
  src/map_service.cpp
  src/notify.cpp
  src/pipeline_thread.cpp
  src/pose_message.cpp
  src/publishing.cpp
  src/silence_watch.cpp
  src/start_pose.cpp
  src/startup.cpp
  src/status.cpp
  src/status_window.cpp
  src/threads.cpp)
add_library(pceslam::daemon ALIAS pceslam_daemon)
target_include_directories(pceslam_daemon PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(pceslam_daemon
  PUBLIC pceslam::drivers pceslam::pipeline pceslam::store pceslam::transport spdlog::spdlog
  PRIVATE PkgConfig::SYSTEMD)
pceslam_warnings(pceslam_daemon)

add_executable(pceslamd src/main.cpp)
target_link_libraries(pceslamd PRIVATE pceslam::daemon CLI11::CLI11)
pceslam_warnings(pceslamd)
install(TARGETS pceslamd RUNTIME DESTINATION bin)
