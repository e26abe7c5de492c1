add_library(pceslam_pipeline STATIC
  src/config.cpp
  src/backend.cpp
  src/features.cpp
  src/geo.cpp
  src/geometry.cpp
  src/voxels.cpp
  src/local_map.cpp
  src/loop_closure.cpp
  src/tiled_map.cpp
  src/tiles.cpp
  src/odometry.cpp
  src/place_descriptor.cpp
  src/pose_graph.cpp
  src/sweep_to_map.cpp
  src/sweep_to_sweep.cpp
  src/relocalise.cpp
  src/standstill.cpp)
add_library(pceslam::pipeline ALIAS pceslam_pipeline)
target_include_directories(pceslam_pipeline PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(pceslam_pipeline PUBLIC pceslam::drivers pceslam::settings Eigen3::Eigen TBB::tbb Threads::Threads)
pceslam_warnings(pceslam_pipeline)
# Map frame <-> WGS-84 (geo.cpp).
target_include_directories(pceslam_pipeline SYSTEM PRIVATE ${GeographicLib_INCLUDE_DIRS})
target_link_libraries(pceslam_pipeline PRIVATE ${GeographicLib_LIBRARIES})
# The pose graph (pose_graph.cpp): Ceres, private to the back end.
find_package(Ceres REQUIRED)
target_link_libraries(pceslam_pipeline PRIVATE Ceres::ceres)
