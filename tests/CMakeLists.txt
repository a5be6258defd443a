add_library(bipm_testing STATIC testing/test_util.cc)
target_include_directories(bipm_testing PUBLIC ${PROJECT_SOURCE_DIR}/lib ${PROJECT_SOURCE_DIR}/tests)
target_link_libraries(bipm_testing PUBLIC bipm::core GTest::gtest opencv_core)
target_compile_definitions(bipm_testing PRIVATE BIPM_SOURCE_DIR="${PROJECT_SOURCE_DIR}" BIPM_BINARY_DIR="${PROJECT_BINARY_DIR}")
bipm_use_pch(bipm_testing TEST)

foreach(layer core image geometry camera robotcar bev synth calib dataset infer pipeline apps reliability slurm
        layering)
  if(EXISTS ${CMAKE_CURRENT_SOURCE_DIR}/${layer}/CMakeLists.txt)
    add_subdirectory(${layer})
  endif()
endforeach()
