# Tests of lib/pipeline: the stages' runners end to end on synthetic
# traversals (the tests of lower layers that need a traversal on disk also
# write it with pipeline/synth.h).

# `bipm synth`: the traversal on disk, read back by the RobotCar readers.
bipm_add_test(NAME pipeline_synth SOURCES synth_traversal_test.cc
  DEPS bipm::pipeline bipm_testing
  # The whole traversal written with 1 and 2 threads.
  TSAN_FILTER "SynthDeterminism.*")
add_dependencies(test_pipeline_synth bipm)

# --shard K/N + `bipm merge` (issue 9) of pairs and ipm outputs, without Slurm.
bipm_add_test(NAME shard_merge SOURCES shard_merge_test.cc DEPS bipm::pipeline bipm_testing)
add_dependencies(test_shard_merge bipm)
