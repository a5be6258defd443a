# PyTorch reference fixtures come from a python3 that has torch and onnx
# (Debian's python3-torch lives in /usr/bin/python3, which may not be the
# first python3 on PATH). Without one the setup test exits 77 (skipped) and
# the C++ comparisons GTEST_SKIP with a message.
if(NOT BIPM_TORCH_PYTHON)
  find_program(BIPM_PATH_PYTHON3 python3)
  foreach(candidate /usr/bin/python3 ${BIPM_PATH_PYTHON3})
    if(EXISTS "${candidate}")
      execute_process(COMMAND "${candidate}" -c "import torch, onnx, yaml, PIL"
        RESULT_VARIABLE torch_rc OUTPUT_QUIET ERROR_QUIET)
      if(torch_rc EQUAL 0)
        set(BIPM_TORCH_PYTHON "${candidate}" CACHE FILEPATH "python3 with torch and onnx" FORCE)
        break()
      endif()
    endif()
  endforeach()
endif()
if(BIPM_TORCH_PYTHON)
  set(infer_python "${BIPM_TORCH_PYTHON}")
else()
  message(STATUS "No python3 with torch+onnx: PyTorch-vs-C++ tests will be skipped")
  set(infer_python python3)
endif()

set(INFER_FIXTURES ${CMAKE_CURRENT_BINARY_DIR}/torch_fixtures)
add_test(NAME infer_torch_fixtures
  COMMAND ${infer_python} ${PROJECT_SOURCE_DIR}/scripts/ist_gan/make_test_fixtures.py ${INFER_FIXTURES})
set_tests_properties(infer_torch_fixtures PROPERTIES
  FIXTURES_SETUP infer_torch SKIP_RETURN_CODE 77 TIMEOUT 300)

add_test(NAME infer_ist_chain
  COMMAND ${infer_python} ${CMAKE_CURRENT_SOURCE_DIR}/ist_chain_test.py)
set_tests_properties(infer_ist_chain PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 300
  ENVIRONMENT "BIPM_SOURCE_DIR=${PROJECT_SOURCE_DIR}")

add_test(NAME infer_ist_train
  COMMAND ${infer_python} ${CMAKE_CURRENT_SOURCE_DIR}/ist_train_test.py)
set_tests_properties(infer_ist_train PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 120
  ENVIRONMENT "BIPM_SOURCE_DIR=${PROJECT_SOURCE_DIR}")

bipm_add_test(NAME infer
  SOURCES spatial_transform_test.cc generator_test.cc eval_metrics_test.cc
  DEPS bipm::infer bipm_testing
  TIMEOUT 300)
add_dependencies(test_infer bipm)
set_tests_properties(infer PROPERTIES FIXTURES_REQUIRED infer_torch)
set_property(TEST infer APPEND PROPERTY ENVIRONMENT "BIPM_INFER_FIXTURES=${INFER_FIXTURES}")

# The CPU recipe's script end to end, tiny (about 40 s); needs the torch python.
if(BIPM_TORCH_PYTHON)
  add_test(NAME infer_train_cpu_quick
    COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/train_cpu_quick_test.sh ${PROJECT_SOURCE_DIR}
            ${CMAKE_CURRENT_BINARY_DIR}/train_cpu_quick)
  set_tests_properties(infer_train_cpu_quick PROPERTIES TIMEOUT 600
    ENVIRONMENT "BIPM=$<TARGET_FILE:bipm>;PYTHON=${BIPM_TORCH_PYTHON}")
endif()
