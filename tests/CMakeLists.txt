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

  # The fleet in containers (tests/container/fleet_container_test.sh): deploy/compose.yaml with
  # podman-compose, from the image of this build's install tree. Label: container; skipped
  # (exit 77, saying why) where podman cannot run containers. container_full_build_test does the
  # same from the full two-stage image build (labels container and long: REACQ_LONG=1 only).
  add_test(NAME container_fleet_test
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/container/fleet_container_test.sh
            ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
  set_tests_properties(container_fleet_test PROPERTIES LABELS container TIMEOUT 900
    SKIP_RETURN_CODE 77 RUN_SERIAL TRUE)
  add_test(NAME container_full_build_test
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/container/fleet_container_test.sh
            ${PROJECT_BINARY_DIR} ${PROJECT_SOURCE_DIR})
  set_tests_properties(container_full_build_test PROPERTIES LABELS "container;long"
    TIMEOUT 5400 SKIP_RETURN_CODE 77 RUN_SERIAL TRUE ENVIRONMENT REACQ_CONTAINER_FULL=1)
endif()
