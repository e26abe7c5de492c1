# DDS types from IDL (idlc at build time) and the Cyclone DDS C API behind pceslam::transport.

# idlc_generate makes an INTERFACE library whose sources compile into every target linking it;
# they go into a static library of their own so that the generated C gets no warning flags and
# reaches no one past pceslam_transport.
idlc_generate(TARGET pceslam_transport_idl_gen
  FILES ${CMAKE_CURRENT_SOURCE_DIR}/idl/pceslam.idl ${CMAKE_CURRENT_SOURCE_DIR}/idl/ros2.idl
  DEFAULT_EXTENSIBILITY final)
add_library(pceslam_transport_idl STATIC)
target_link_libraries(pceslam_transport_idl PRIVATE pceslam_transport_idl_gen PUBLIC CycloneDDS::ddsc)
target_include_directories(pceslam_transport_idl PUBLIC ${CMAKE_CURRENT_BINARY_DIR})  # pceslam.h, ros2.h
set_target_properties(pceslam_transport_idl PROPERTIES POSITION_INDEPENDENT_CODE ON LINKER_LANGUAGE C)

add_library(pceslam_transport STATIC
  src/convert.cpp
  src/convert_map.cpp
  src/cyclone_xml.cpp
  src/map_publisher.cpp
  src/participant.cpp
  src/publisher.cpp
  src/roudi.cpp
  src/subscriber.cpp)
add_library(pceslam::transport ALIAS pceslam_transport)
target_include_directories(pceslam_transport PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(pceslam_transport PRIVATE pceslam_transport_idl CycloneDDS::ddsc)
set_target_properties(pceslam_transport PROPERTIES POSITION_INDEPENDENT_CODE ON)
pceslam_warnings(pceslam_transport)
