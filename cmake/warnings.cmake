# One place for the warning set; every target of the project calls it.
function(pceslam_warnings target)
  target_compile_options(${target} PRIVATE
    -Wall -Wextra -Wpedantic -Wconversion -Wsign-conversion -Wshadow
    -Wnon-virtual-dtor -Wold-style-cast -Wcast-align -Woverloaded-virtual
    -Wnull-dereference -Wdouble-promotion -Wformat=2 -Wimplicit-fallthrough)
  if(PCESLAM_WERROR)
    target_compile_options(${target} PRIVATE -Werror)
  endif()
endfunction()
