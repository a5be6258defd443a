bipm_add_test(NAME synth
  SOURCES synth_world_test.cc synth_render_test.cc synth_traversal_test.cc
  DEPS bipm::synth bipm::robotcar bipm_testing)
add_dependencies(test_synth bipm)
