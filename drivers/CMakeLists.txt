
add_library(pceslam_drivers STATIC
  src/capture_edit.cpp
  src/counters.cpp
  src/data_packet.cpp
  src/files.cpp
  src/kitti_source.cpp
  src/nmea.cpp
  src/packet_writer.cpp
  src/pcap_source.cpp
  src/pcd.cpp
  src/pcd_io.cpp
  src/position_packet.cpp
  src/process.cpp
  src/sensor_driver.cpp
  src/sensor_model.cpp
  src/sweep_assembler.cpp
  src/time_resolver.cpp
  src/tum.cpp
  src/udp_source.cpp)
add_library(pceslam::drivers ALIAS pceslam_drivers)
target_include_directories(pceslam_drivers PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_include_directories(pceslam_drivers SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_link_libraries(pceslam_drivers
  PUBLIC Boost::headers Threads::Threads
  PRIVATE PkgConfig::PCAP ${PCL_IO_LIBRARIES} ${PCL_COMMON_LIBRARIES} liblzf::liblzf)
set_target_properties(pceslam_drivers PROPERTIES POSITION_INDEPENDENT_CODE ON)
pceslam_warnings(pceslam_drivers)
