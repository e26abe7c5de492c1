add_executable(pceslam-echo main.cpp format.cpp tile_pcd.cpp)
target_link_libraries(pceslam-echo PRIVATE pceslam::transport pceslam::store CLI11::CLI11)
pceslam_warnings(pceslam-echo)
install(TARGETS pceslam-echo RUNTIME DESTINATION bin)
