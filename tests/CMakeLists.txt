# Test library, unit tests per layer, and the tools kept apart from the product (eval, bench).
foreach(dir testlib core pg server e2e client eval bench)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
