add_subdirectory(decode)
add_subdirectory(bench)
