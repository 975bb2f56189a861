# The Slurm integration test (label `slurm`): a real one-node Slurm cluster on this machine runs
# cluster/slurm/satsplat-run.sbatch on the tiny scene. It installs Debian's slurm-wlm and munge when missing and
# needs root; it returns 77 (skipped) where it cannot run. Run it with: ctest -L slurm --output-on-failure
add_test(NAME slurm/one_node_run
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/slurm_one_node_test.sh $<TARGET_FILE:satsplat>
                 ${CMAKE_CURRENT_BINARY_DIR}/one_node_run)
set_tests_properties(slurm/one_node_run PROPERTIES LABELS "slurm" TIMEOUT 900 RUN_SERIAL TRUE
                     SKIP_RETURN_CODE 77)
# The sbatch template's signal forwarding and requeue on the interrupted exit status, with stub `satsplat` and
# `scontrol` (no Slurm needed).
add_test(NAME slurm/sbatch_requeue
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/sbatch_requeue_test.sh
                 ${PROJECT_SOURCE_DIR}/cluster/slurm/satsplat-run.sbatch ${CMAKE_CURRENT_BINARY_DIR}/sbatch_requeue)
set_tests_properties(slurm/sbatch_requeue PROPERTIES LABELS "slurm" TIMEOUT 120)
