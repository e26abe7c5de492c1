add_library(pceslam_sim STATIC
  src/body_motion.cpp
  src/calibration.cpp
  src/config.cpp
  src/drive.cpp
  src/overview.cpp
  src/path.cpp
  src/scenario.cpp
  src/terrain.cpp
  src/world.cpp)
add_library(pceslam::sim ALIAS pceslam_sim)
target_include_directories(pceslam_sim PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# pceslam/pipeline/parallel.hpp only (header-only: oneTBB serial under ThreadSanitizer)
target_include_directories(pceslam_sim PRIVATE ${PROJECT_SOURCE_DIR}/pipeline/include)
target_include_directories(pceslam_sim SYSTEM PRIVATE ${GeographicLib_INCLUDE_DIRS})
target_link_libraries(pceslam_sim
  PUBLIC pceslam::drivers pceslam::settings Eigen3::Eigen
  PRIVATE pceslam::plot embree TBB::tbb ${GeographicLib_LIBRARIES})
pceslam_warnings(pceslam_sim)

add_executable(pceslam-sim src/main.cpp)
target_link_libraries(pceslam-sim PRIVATE pceslam::sim CLI11::CLI11)
pceslam_warnings(pceslam-sim)
install(TARGETS pceslam-sim RUNTIME DESTINATION bin)
