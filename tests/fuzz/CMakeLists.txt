# libFuzzer targets, one per parser of outside input (BIPM_FUZZ=ON, clang).
# The libraries are instrumented by the top-level BIPM_FUZZ flags; each target
# links libFuzzer's main. Run them with scripts/fuzz.sh.
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "BIPM_FUZZ needs clang (CXX=clang++)")
endif()

# The dataset readers are compiled in directly so that fuzzing does not need
# the whole dataset layer (synth, pairs, ...).
set(BIPM_FUZZ_TARGETS
  "timestamps|bipm::robotcar|"
  "vo|bipm::robotcar|"
  "ins|bipm::robotcar|"
  "gps|bipm::robotcar|"
  "extrinsics|bipm::robotcar|"
  "sdk_model|bipm::camera|"
  "lut|bipm::camera|"
  "calibration|bipm::bev|"
  "tags|bipm::core,yaml-cpp|${PROJECT_SOURCE_DIR}/lib/dataset/manifest_select.cc"
  "pair_record|bipm::core,yaml-cpp|${PROJECT_SOURCE_DIR}/lib/dataset/pairs_manifest.cc"
  "image|bipm::robotcar|"
)
set(BIPM_FUZZ_NAMES "")
foreach(spec ${BIPM_FUZZ_TARGETS})
  string(REPLACE "|" ";" parts "${spec}")
  list(GET parts 0 name)
  list(GET parts 1 deps)
  list(GET parts 2 extra)
  string(REPLACE "," ";" deps "${deps}")
  add_executable(fuzz_${name} fuzz_${name}.cc ${extra})
  target_include_directories(fuzz_${name} PRIVATE ${PROJECT_SOURCE_DIR}/lib ${PROJECT_SOURCE_DIR}/tests)
  target_compile_options(fuzz_${name} PRIVATE ${BIPM_WARNINGS})
  target_link_libraries(fuzz_${name} PRIVATE ${deps})
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
  bipm_use_pch(fuzz_${name})
  list(APPEND BIPM_FUZZ_NAMES fuzz_${name})
endforeach()
add_custom_target(bipm_fuzz_all DEPENDS ${BIPM_FUZZ_NAMES})
