#pragma once
// Sub-commands of the `satsplat` executable. Each registers its CLI11 sub-app and its callback; the callback
// throws satsplat::Error (src/util/error.h) on bad input, and main turns that into one line and exit code 1.

namespace CLI {
class App;
}

namespace satsplat::cli {
void RegisterDatasetCommand(CLI::App& app);      // satsplat dataset info DIR [--json]
void RegisterBenchCommand(CLI::App& app);        // satsplat bench raster|read [--json]
void RegisterEvalCommand(CLI::App& app);         // satsplat eval dsm --pred P.tif --gt G.tif ...
void RegisterSynthCommand(CLI::App& app);        // satsplat synth --preset P --seed N --out DIR
void RegisterReconstructCommand(CLI::App& app);  // satsplat reconstruct DATASET --out OUT ...
void RegisterDemoCommand(CLI::App& app);         // satsplat demo
void RegisterStereoCommand(CLI::App& app);       // satsplat stereo DATASET --out DSM.tif --aoi ...
void RegisterPlanCommand(CLI::App& app);         // satsplat plan DATASET --out plan.json ...
void RegisterRunCommand(CLI::App& app);          // satsplat run plan.json --out OUT ... (MPI)
void RegisterMosaicCommand(CLI::App& app);       // satsplat mosaic OUT
void RegisterWorkerCommand(CLI::App& app);       // satsplat worker --backend B [--model DIR]
void RegisterRenderCommand(CLI::App& app);  // satsplat render MODEL --out DIR [--view AZ,EL,ZOOM] ...
void RegisterDepthCommand(CLI::App& app);   // satsplat depth DATASET --worker CMD [--model DIR] [--out DIR]
void RegisterReportCommand(CLI::App& app);  // satsplat report OUT [--no-render]
}  // namespace satsplat::cli
