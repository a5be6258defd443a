# A real single-node Slurm cluster (munged + slurmctld + slurmd on localhost)
# running scripts/slurm/ (issue 9). Needs root and the Debian packages
# slurm-wlm and munge; skipped (exit 77) otherwise. `ctest -L slurm` runs it alone.
add_test(NAME slurm_cluster
  COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/slurm_cluster_test.sh ${PROJECT_SOURCE_DIR} $<TARGET_FILE:bipm>)
set_tests_properties(slurm_cluster PROPERTIES
  LABELS slurm
  SKIP_RETURN_CODE 77
  TIMEOUT 240
  # The node offers every core to the job array; nothing else should compete.
  RUN_SERIAL TRUE)
