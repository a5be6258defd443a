# One helper to add a project library and one to add a test, so every target
# gets the same warnings, include root and dependencies.
set(BIPM_WARNINGS -Wall -Wextra -Wpedantic -Wno-deprecated-enum-enum-conversion)

# Precompiled headers: most of a translation unit's compile time is parsing
# the standard library, OpenCV, Eigen and TBB (about 5 of 10 s per file here),
# so two anchor targets precompile them once per build and every other target
# reuses theirs: bipm_pch for libraries, the app and the fuzz targets,
# bipm_pch_test (the same plus GoogleTest) for the tests. Both carry the
# flags and definitions of their consumers (GTest's GTEST_HAS_PTHREAD for the
# tests); definitions a consumer adds on top (BIPM_SOURCE_DIR, glog's) are not
# used by these headers. -DBIPM_PCH=OFF builds without them, which also shows
# any file that forgot an include the PCH gave it.
option(BIPM_PCH "Reuse precompiled common headers across targets" ON)
set(BIPM_PCH_HEADERS
  <algorithm> <array> <atomic> <chrono> <cmath> <cstdint> <cstdio> <cstring>
  <filesystem> <fstream> <functional> <iomanip> <iostream> <limits> <map>
  <memory> <mutex> <optional> <set> <sstream> <string> <utility> <vector>
  <Eigen/Core> <Eigen/Geometry>
  <opencv2/core.hpp> <opencv2/imgproc.hpp> <opencv2/imgcodecs.hpp>
  <tbb/blocked_range.h> <tbb/parallel_for.h>)

function(bipm_add_pch_anchor name)
  add_library(${name} STATIC ${PROJECT_SOURCE_DIR}/cmake/pch_anchor.cc)
  target_compile_options(${name} PRIVATE ${BIPM_WARNINGS})
  target_link_libraries(${name} PRIVATE ${ARGN})
  target_precompile_headers(${name} PRIVATE ${BIPM_PCH_HEADERS})
endfunction()

if(BIPM_PCH)
  bipm_add_pch_anchor(bipm_pch opencv_core opencv_imgproc opencv_imgcodecs Eigen3::Eigen TBB::tbb)
endif()

# bipm_use_pch(target [TEST]): target reuses the anchor's precompiled headers.
# The include folders are added so that a compiler which rejects the PCH
# falls back to parsing the same headers instead of failing.
function(bipm_use_pch target)
  if(NOT BIPM_PCH)
    return()
  endif()
  cmake_parse_arguments(ARG "TEST" "" "" ${ARGN})
  set(anchor bipm_pch)
  if(ARG_TEST)
    if(NOT TARGET bipm_pch_test)
      bipm_add_pch_anchor(bipm_pch_test opencv_core opencv_imgproc opencv_imgcodecs Eigen3::Eigen
        TBB::tbb GTest::gtest)
      target_precompile_headers(bipm_pch_test PRIVATE <gtest/gtest.h>)
    endif()
    set(anchor bipm_pch_test)
  endif()
  target_include_directories(${target} SYSTEM PRIVATE ${OpenCV_INCLUDE_DIRS} ${EIGEN3_INCLUDE_DIRS})
  target_precompile_headers(${target} REUSE_FROM ${anchor})
endfunction()

# bipm_add_library(NAME name SOURCES ... DEPS ...)
function(bipm_add_library)
  cmake_parse_arguments(ARG "" "NAME" "SOURCES;DEPS" ${ARGN})
  add_library(bipm_${ARG_NAME} STATIC ${ARG_SOURCES})
  target_include_directories(bipm_${ARG_NAME} PUBLIC ${PROJECT_SOURCE_DIR}/lib)
  target_compile_options(bipm_${ARG_NAME} PRIVATE ${BIPM_WARNINGS})
  target_link_libraries(bipm_${ARG_NAME} PUBLIC ${ARG_DEPS})
  bipm_use_pch(bipm_${ARG_NAME})
  add_library(bipm::${ARG_NAME} ALIAS bipm_${ARG_NAME})
endfunction()

# bipm_add_test(NAME name SOURCES ... DEPS ... [LABELS ...] [TIMEOUT s]
#               [TSAN_FILTER gtest-filter])
# TSAN_FILTER: the cases a ThreadSanitizer build runs (GTEST_FILTER), for
# suites whose other cases are single-threaded or too slow under TSan.
function(bipm_add_test)
  cmake_parse_arguments(ARG "" "NAME;TIMEOUT;TSAN_FILTER" "SOURCES;DEPS;LABELS" ${ARGN})
  add_executable(test_${ARG_NAME} ${ARG_SOURCES})
  target_include_directories(test_${ARG_NAME} PRIVATE ${PROJECT_SOURCE_DIR}/lib ${PROJECT_SOURCE_DIR}/tests)
  target_compile_options(test_${ARG_NAME} PRIVATE ${BIPM_WARNINGS})
  target_compile_definitions(test_${ARG_NAME} PRIVATE
    BIPM_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    BIPM_BINARY_DIR="${PROJECT_BINARY_DIR}")
  target_link_libraries(test_${ARG_NAME} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gtest_main)
  bipm_use_pch(test_${ARG_NAME} TEST)
  add_test(NAME ${ARG_NAME} COMMAND test_${ARG_NAME})
  if(NOT ARG_TIMEOUT)
    set(ARG_TIMEOUT 600)
  endif()
  # Sanitizer builds run several times slower (scripts/test.sh, docs/reliability.md).
  if(BIPM_SANITIZE OR BIPM_TSAN OR BIPM_FUZZ)
    math(EXPR ARG_TIMEOUT "${ARG_TIMEOUT} * 4")
  endif()
  set_tests_properties(${ARG_NAME} PROPERTIES TIMEOUT ${ARG_TIMEOUT}
    ENVIRONMENT "BIPM_EXE=$<TARGET_FILE:bipm>;BIPM_SHARED_DIR=${PROJECT_SOURCE_DIR}/../shared")
  if(ARG_LABELS)
    set_tests_properties(${ARG_NAME} PROPERTIES LABELS "${ARG_LABELS}")
  endif()
  if(BIPM_TSAN AND ARG_TSAN_FILTER)
    set_property(TEST ${ARG_NAME} APPEND PROPERTY ENVIRONMENT "GTEST_FILTER=${ARG_TSAN_FILTER}")
  endif()
endfunction()
