# client/python: the `reacq` Python package. The stubs are generated at build time from proto/
# with Debian's python3-grpc-tools (python3 -m grpc_tools.protoc) into
# BUILD/python/reacq/v1/, next to a copy of the package's sources, so that the build tree is
# importable (PYTHONPATH=BUILD/python) and the tests run on it. `cmake --install` puts the
# package in PREFIX/lib/python3.X/dist-packages: Debian's python3 finds it there for the
# /usr/local prefix, else with PYTHONPATH=PREFIX/lib/python3.X/dist-packages.
if(NOT REACQ_PYTHON3)
  find_program(REACQ_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
  find_program(REACQ_PYTHON3 NAMES python3)
endif()
execute_process(COMMAND ${REACQ_PYTHON3} -c "import grpc_tools.protoc, grpc"
                RESULT_VARIABLE REACQ_PY_GRPC_MISSING OUTPUT_QUIET ERROR_QUIET)
if(NOT REACQ_PYTHON3 OR REACQ_PY_GRPC_MISSING)
  message(STATUS "client/python: python3 with grpc_tools and grpc not found "
                 "(python3-grpc-tools, python3-grpcio): the reacq Python package is not built")
  return()
endif()
execute_process(
  COMMAND ${REACQ_PYTHON3} -c "import sys; print('%d.%d' % sys.version_info[:2])"
  OUTPUT_VARIABLE REACQ_PY_VERSION OUTPUT_STRIP_TRAILING_WHITESPACE)
set(REACQ_PY_DIR ${PROJECT_BINARY_DIR}/python CACHE INTERNAL "the importable reacq package")
set(REACQ_PY_INSTALL_DIR ${CMAKE_INSTALL_LIBDIR}/python${REACQ_PY_VERSION}/dist-packages)
if(CMAKE_INSTALL_LIBDIR MATCHES "^lib/")  # lib/x86_64-linux-gnu: Python's path is lib/
  set(REACQ_PY_INSTALL_DIR lib/python${REACQ_PY_VERSION}/dist-packages)
endif()

set(proto_dir ${PROJECT_SOURCE_DIR}/proto)
set(out ${REACQ_PY_DIR}/reacq)
set(generated ${out}/v1/reacq_pb2.py ${out}/v1/reacq_pb2_grpc.py)
add_custom_command(
  OUTPUT ${generated} ${out}/v1/__init__.py
  COMMAND ${CMAKE_COMMAND} -E make_directory ${out}/v1
  COMMAND ${REACQ_PYTHON3} -m grpc_tools.protoc -I${proto_dir} --python_out=${REACQ_PY_DIR}
          --grpc_python_out=${REACQ_PY_DIR} ${proto_dir}/reacq/v1/reacq.proto
  COMMAND ${CMAKE_COMMAND} -E touch ${out}/v1/__init__.py
  DEPENDS ${proto_dir}/reacq/v1/reacq.proto
  COMMENT "Generating the Python stubs of reacq.v1 (grpc_tools.protoc)")

set(sources __init__.py client.py)
set(copied "")
foreach(f ${sources})
  add_custom_command(OUTPUT ${out}/${f}
    COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_SOURCE_DIR}/reacq/${f} ${out}/${f}
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/reacq/${f})
  list(APPEND copied ${out}/${f})
endforeach()
add_custom_target(reacq_python ALL DEPENDS ${generated} ${out}/v1/__init__.py ${copied})

install(DIRECTORY ${out} DESTINATION ${REACQ_PY_INSTALL_DIR}
        FILES_MATCHING PATTERN "*.py" PATTERN "__pycache__" EXCLUDE)

# pytest against a real reacq-server (label client): every call, errors, a Detect stream of
# the demo's frames (samples/box_in_scene.png and reacq-make-warps' warped copies), tokens, and
# the examples.
if(REACQ_BUILD_TESTS AND TARGET reacq-server)
  execute_process(COMMAND ${REACQ_PYTHON3} -c "import pytest"
                  RESULT_VARIABLE REACQ_PY_PYTEST_MISSING OUTPUT_QUIET ERROR_QUIET)
  if(REACQ_PY_PYTEST_MISSING)
    message(STATUS "client/python: python3-pytest not found: its tests are not registered")
  else()
    add_test(NAME reacq_python_test
      COMMAND ${CMAKE_COMMAND} -E env PYTHONPATH=${REACQ_PY_DIR} PYTHONDONTWRITEBYTECODE=1
              REACQ_SERVER=$<TARGET_FILE:reacq-server> REACQ_SOURCE_DIR=${PROJECT_SOURCE_DIR}
              REACQ_MAKE_WARPS=${PROJECT_BINARY_DIR}/tests/e2e/reacq-make-warps
              REACQ_CTL=$<TARGET_FILE:reacqctl>
              ${REACQ_PYTHON3} -m pytest -q -p no:cacheprovider
              ${CMAKE_CURRENT_SOURCE_DIR}/tests)
    set_tests_properties(reacq_python_test PROPERTIES LABELS client TIMEOUT 300)
  endif()
endif()
