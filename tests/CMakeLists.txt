# Test library, unit tests per layer, and the tools kept apart from the product (eval, bench).
foreach(dir testlib core pg server e2e client eval bench)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()

# What of deploy/ can be checked here (YAML, probes, the entry command from an install tree, the
# container's runtime packages): deploy/check.sh. Label: deploy.
if(REACQ_BUILD_TESTS)
  add_test(NAME deploy_check COMMAND bash ${PROJECT_SOURCE_DIR}/deploy/check.sh ${PROJECT_BINARY_DIR})
  set_tests_properties(deploy_check PROPERTIES LABELS deploy)
endif()
