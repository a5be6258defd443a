# One helper to add a project library and one to add a test, so every target
# gets the same warnings, include root and dependencies.
set(BIPM_WARNINGS -Wall -Wextra -Wpedantic -Wno-deprecated-enum-enum-conversion)

# bipm_add_library(NAME name SOURCES ... DEPS ...)
function(bipm_add_library)
  cmake_parse_arguments(ARG "" "NAME" "SOURCES;DEPS" ${ARGN})
  add_library(bipm_${ARG_NAME} STATIC ${ARG_SOURCES})
  target_include_directories(bipm_${ARG_NAME} PUBLIC ${PROJECT_SOURCE_DIR}/lib)
  target_compile_options(bipm_${ARG_NAME} PRIVATE ${BIPM_WARNINGS})
  target_link_libraries(bipm_${ARG_NAME} PUBLIC ${ARG_DEPS})
  add_library(bipm::${ARG_NAME} ALIAS bipm_${ARG_NAME})
endfunction()

# bipm_add_test(NAME name SOURCES ... DEPS ... [LABELS ...] [TIMEOUT s])
function(bipm_add_test)
  cmake_parse_arguments(ARG "" "NAME;TIMEOUT" "SOURCES;DEPS;LABELS" ${ARGN})
  add_executable(test_${ARG_NAME} ${ARG_SOURCES})
  target_include_directories(test_${ARG_NAME} PRIVATE ${PROJECT_SOURCE_DIR}/lib ${PROJECT_SOURCE_DIR}/tests)
  target_compile_options(test_${ARG_NAME} PRIVATE ${BIPM_WARNINGS})
  target_compile_definitions(test_${ARG_NAME} PRIVATE
    BIPM_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
    BIPM_BINARY_DIR="${PROJECT_BINARY_DIR}")
  target_link_libraries(test_${ARG_NAME} PRIVATE ${ARG_DEPS} GTest::gtest GTest::gtest_main)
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
endfunction()
