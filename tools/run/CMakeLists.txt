add_executable(pceslam-run main.cpp)
target_link_libraries(pceslam-run PRIVATE pceslam::pipeline pceslam::eval CLI11::CLI11)
pceslam_warnings(pceslam-run)
install(TARGETS pceslam-run RUNTIME DESTINATION bin)
