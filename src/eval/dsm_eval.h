#pragma once
// `satsplat eval dsm`: reads a predicted DSM, a ground-truth DSM (and optionally its DFC2019 box file and LAS
// class raster), brings them onto the ground-truth grid, scores them (eval/dsm_metrics.h) and reports JSON, a
// text summary and quicklook PNGs (docs/eval.md).

#include <filesystem>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>

#include "eval/dsm_metrics.h"
#include "io/raster.h"

namespace satsplat::eval {

// Signed error maps are coloured over [-5, 5] m: half the paper's 10 m clip, so that metre-level errors are
// clearly coloured and everything at or beyond 5 m saturates.
inline constexpr double kErrorMapRangeM = 5.0;

struct DsmEvalInputs {
  std::filesystem::path pred;                   // predicted DSM (any GDAL raster with a geotransform)
  std::filesystem::path gt;                     // ground-truth DSM
  std::optional<std::filesystem::path> gt_txt;  // DFC2019 <AOI>_DSM.txt: the evaluation box
  std::optional<std::filesystem::path> cls;     // LAS classes (DFC2019 <AOI>_CLS.tif): 9 water, 6 building
};

// The ground-truth box and what was done to bring the inputs onto it.
struct DsmEvalGrid {
  io::GeoReference box;  // geotransform of the box, CRS of the ground truth
  int width = 0, height = 0;
  bool pred_reprojected = false;  // the prediction was in another CRS
  bool pred_resampled = false;    // the prediction grid was not the box grid (bilinear resampling)
};

struct DsmReport {
  DsmEvalInputs inputs;
  DsmScoreOptions options;
  DsmEvalGrid grid;
  DsmPair pair;
  DsmEvaluation evaluation;
};

// Loads the inputs onto the ground-truth box with the margin the options' search needs. Throws FileError naming
// the file and the problem: unreadable, no georeference, a box the ground truth does not cover or is not
// aligned with, no overlap, only nodata, a CRS that cannot be transformed.
DsmPair LoadDsmPair(const DsmEvalInputs& inputs, const DsmScoreOptions& options, DsmEvalGrid* grid = nullptr);

// LoadDsmPair + EvaluateDsm.
DsmReport EvaluateDsmFiles(const DsmEvalInputs& inputs, const DsmScoreOptions& options);

// The report fields of docs/eval.md (mae_reg_m, mae_m, offset_m, rmse_m, median_ae_m, completeness, buildings,
// dsmr, ...). Non-finite numbers are written as null.
nlohmann::json ToJson(const DsmReport& report);
// A few lines for the terminal.
std::string ToText(const DsmReport& report);

struct DsmQuicklookPaths {
  // The registered signed error, io::ErrorQuicklook over +-kErrorMapRangeM (colour bar, north, scale bar).
  std::filesystem::path error_png;
  // The prediction over the box, io::HeightQuicklook with the ground truth's stretch (hill-shade, colour bar).
  std::filesystem::path dsm_png;
};
// Writes <out_dir>/<stem>_error.png and <out_dir>/<stem>_dsm.png (atomically); creates out_dir.
DsmQuicklookPaths WriteDsmQuicklooks(const DsmReport& report, const std::filesystem::path& out_dir,
                                     const std::string& stem);

// Bilinear sample of a row-major plane at pixel-centre coordinates (x = col, y = row): neighbours with zero
// weight are not read; NaN when a weighted neighbour is NaN or outside.
float SampleBilinear(const float* z, int width, int height, double x, double y);

}  // namespace satsplat::eval
