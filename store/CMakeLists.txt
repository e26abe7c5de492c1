# The map on disk: tiles as PCD files and the index that names them (pceslam::store). The
# pipeline's tiles in RAM (pipeline/tiles.hpp, tiled_map.hpp) are what it reads and writes.
add_library(pceslam_store STATIC
  src/tile_pcd.cpp
  src/tile_store.cpp)
add_library(pceslam::store ALIAS pceslam_store)
target_include_directories(pceslam_store PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(pceslam_store PUBLIC pceslam::pipeline PRIVATE pceslam::drivers)
pceslam_warnings(pceslam_store)
# PCD through PCL, checksums through OpenSSL (both private to the store).
target_include_directories(pceslam_store SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
target_link_libraries(pceslam_store PRIVATE ${PCL_IO_LIBRARIES} ${PCL_COMMON_LIBRARIES} OpenSSL::Crypto)
