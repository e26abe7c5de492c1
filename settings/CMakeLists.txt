# The one configuration engine (settings/include/pceslam/settings/table.hpp): the key tables of
# the daemon, the pipeline and the simulator, YAML (the only user of yaml-cpp), --set, the
# printed configuration and its JSON Schema.
find_package(yaml-cpp REQUIRED)
add_library(pceslam_settings STATIC
  src/table.cpp
  src/yaml.cpp)
add_library(pceslam::settings ALIAS pceslam_settings)
target_include_directories(pceslam_settings PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
# drivers: json.hpp only (header).
target_link_libraries(pceslam_settings PRIVATE pceslam::drivers yaml-cpp)
pceslam_warnings(pceslam_settings)
