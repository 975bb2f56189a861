satsplat_add_test(eval eval SOURCES dsm_metrics_test.cc dsm_eval_test.cc DEPS satsplat::eval GDAL::GDAL)
satsplat_add_test(eval image_metrics SOURCES image_metrics_test.cc DEPS satsplat::eval)
satsplat_add_test(eval image_eval SOURCES image_eval_test.cc DEPS satsplat::eval GDAL::GDAL)
satsplat_add_test(eval cli SOURCES eval_cli_test.cc eval_images_cli_test.cc DEPS satsplat::eval nlohmann_json::nlohmann_json GDAL::GDAL)
target_include_directories(eval_cli_test PRIVATE ${CMAKE_CURRENT_SOURCE_DIR}/../cli)
target_compile_definitions(eval_cli_test PRIVATE SATSPLAT_EXE="$<TARGET_FILE:satsplat>")
add_dependencies(eval_cli_test satsplat)
satsplat_add_test(eval lpips SOURCES lpips_test.cc DEPS satsplat::eval GDAL::GDAL)
# LPIPS against PyTorch's convolution on random weights (needs the worker environment: SKIPPED without it).
add_test(NAME eval/LpipsAgainstTorch
         COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/lpips_against_torch.sh ${SATSPLAT_WORKER_VENV}
                 $<TARGET_FILE:satsplat> ${PROJECT_SOURCE_DIR}/workers/python)
set_tests_properties(eval/LpipsAgainstTorch PROPERTIES LABELS "eval;worker" SKIP_RETURN_CODE 77 TIMEOUT 300)
