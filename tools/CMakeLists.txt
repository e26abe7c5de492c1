add_subdirectory(plot)
add_subdirectory(sim)
add_subdirectory(decode)
add_subdirectory(bench)
