cmake_minimum_required(VERSION 3.22)
project(reacq VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${CCACHE_PROGRAM})
endif()

option(REACQ_BUILD_TESTS "Build the tests" ON)
option(REACQ_WERROR "Treat warnings as errors" OFF)

set(REACQ_WARNINGS -Wall -Wextra -Wpedantic -Wshadow -Wnon-virtual-dtor)
if(REACQ_WERROR)
  list(APPEND REACQ_WARNINGS -Werror)
endif()

# Sanitizers (scripts/sanitize.sh asan|tsan): REACQ_SANITIZE=address,undefined or thread, in a
# build directory of its own. UBSan does not recover: any undefined behaviour fails the test.
set(REACQ_SANITIZE "" CACHE STRING "Sanitizers to build with: address,undefined | thread | empty")
if(REACQ_SANITIZE)
  if(NOT REACQ_SANITIZE MATCHES "^(address|undefined|thread)(,(address|undefined|thread))*$")
    message(FATAL_ERROR "REACQ_SANITIZE: expected a list of address, undefined, thread")
  endif()
  if(REACQ_SANITIZE MATCHES "thread" AND REACQ_SANITIZE MATCHES "address")
    message(FATAL_ERROR "REACQ_SANITIZE: thread and address cannot be combined")
  endif()
  add_compile_options(-fsanitize=${REACQ_SANITIZE} -fno-sanitize-recover=all
                      -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${REACQ_SANITIZE})
endif()

# libFuzzer harnesses (tests/fuzz, scripts/fuzz.sh): everything built with ASan + UBSan and
# coverage instrumentation; clang only.
option(REACQ_FUZZ "Build the libFuzzer harnesses (clang) with ASan+UBSan" OFF)
if(REACQ_FUZZ)
  add_compile_options(-fsanitize=address,undefined,fuzzer-no-link -fno-sanitize-recover=undefined
                      -fno-omit-frame-pointer -g)
  add_link_options(-fsanitize=address,undefined)
  enable_testing()
endif()

find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs features2d calib3d video videoio)
find_package(OpenCV 4 QUIET OPTIONAL_COMPONENTS tracking)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(spdlog REQUIRED)
find_package(Threads REQUIRED)

include(GNUInstallDirs)

# reacq_library(NAME SOURCES... [DEPS ...]): one library per layer, warnings on.
function(reacq_library name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS;PRIVATE_DEPS" ${ARGN})
  add_library(${name} STATIC ${ARG_SOURCES})
  target_include_directories(${name} PUBLIC ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR})
  target_compile_options(${name} PRIVATE ${REACQ_WARNINGS})
  target_link_libraries(${name} PUBLIC ${ARG_DEPS} PRIVATE ${ARG_PRIVATE_DEPS})
endfunction()

# reacq_program(NAME SOURCES... DEPS ...): an installed program.
function(reacq_program name)
  cmake_parse_arguments(ARG "" "" "SOURCES;DEPS" ${ARGN})
  add_executable(${name} ${ARG_SOURCES})
  target_compile_options(${name} PRIVATE ${REACQ_WARNINGS})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR})
  target_link_libraries(${name} PRIVATE ${ARG_DEPS})
  install(TARGETS ${name} RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
endfunction()

# Where the real sequences live (tests skip with a message when absent; reacq-eval and
# reacq-bench default to it).
get_filename_component(REACQ_DEFAULT_DATA_DIR "${PROJECT_SOURCE_DIR}/../shared/data" ABSOLUTE)
set(REACQ_DATA_DIR "${REACQ_DEFAULT_DATA_DIR}" CACHE PATH "Directory of the shared real data")

if(REACQ_BUILD_TESTS)
  enable_testing()
  # Debian's python3 first (its python3-grpcio, python3-pytest), not another on PATH.
  find_program(REACQ_PYTHON3 NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
  find_program(REACQ_PYTHON3 NAMES python3)
  find_package(GTest REQUIRED)
  include(GoogleTest)
  # reacq_test(NAME SOURCES... DEPS ... [LABELS ...])
  function(reacq_test name)
    cmake_parse_arguments(ARG "" "" "SOURCES;DEPS;LABELS" ${ARGN})
    add_executable(${name} ${ARG_SOURCES})
    target_compile_options(${name} PRIVATE ${REACQ_WARNINGS})
    target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR} ${PROJECT_BINARY_DIR})
    target_compile_definitions(${name} PRIVATE REACQ_DATA_DIR="${REACQ_DATA_DIR}"
                                               REACQ_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
    target_link_libraries(${name} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gmock GTest::gtest_main)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 PROPERTIES LABELS "${ARG_LABELS}")
    # reacq_tests_<label>: builds just the tests of one label (the sanitizer builds use it).
    foreach(label ${ARG_LABELS})
      if(NOT TARGET reacq_tests_${label})
        add_custom_target(reacq_tests_${label})
      endif()
      add_dependencies(reacq_tests_${label} ${name})
    endforeach()
  endfunction()
endif()

add_subdirectory(core)
if(REACQ_BUILD_TESTS)
  add_subdirectory(tests)
else()
  # reacq-eval and reacq-bench are installed programs: built without GTest too (their own tests
  # only with REACQ_BUILD_TESTS).
  add_subdirectory(tests/eval)
  add_subdirectory(tests/bench)
endif()
foreach(dir proto server client)
  if(EXISTS ${PROJECT_SOURCE_DIR}/${dir}/CMakeLists.txt)
    add_subdirectory(${dir})
  endif()
endforeach()
if(REACQ_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
