bipm_add_test(NAME synth
  SOURCES synth_world_test.cc synth_render_test.cc synth_traffic_test.cc
  DEPS bipm::synth bipm::robotcar bipm_testing
  # The rendering with several threads (the rest is the same code, 20x slower).
  TSAN_FILTER "SynthRender.SameSeedSameBytesWithOneAndTwoThreads")
add_dependencies(test_synth bipm)
