#pragma once
// `satsplat eval images`: pairs the images of a prediction folder with a reference folder by file name, scores
// each pair with the paper's image metrics (eval/image_metrics.h) and, from embedding files, FID-CLIP and CMMD;
// reports JSON and a one-line summary (docs/eval.md, "Image evaluation").

#include <filesystem>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <string>
#include <vector>

#include "eval/image_metrics.h"

namespace satsplat::eval {

// Sample scaling onto [0, 1]: 8-bit values are divided by 255, 16-bit by 65535 (the full range of the type, as
// PNG and GeoTIFF viewers show them); floating-point samples are taken as they are.
inline constexpr double kByteFullScale = 255.0;
inline constexpr double kUInt16FullScale = 65535.0;

// File name extensions read as images (case-insensitive); other files in the folders are ignored.
bool IsImageFileName(const std::filesystem::path& path);

// An image on [0, 1] and its validity: pixels equal to the file's nodata value (in any band), NaN, or with
// alpha 0 (a PNG of 2 or 4 bands: grey or RGB plus alpha, the alpha band dropped) are invalid. Throws FileError
// naming the path when it cannot be read or has a sample type other than 8-bit, 16-bit unsigned or float.
struct LoadedImage {
  io::Image image;
  PixelMask valid;  // width * height, 1 = valid
};
LoadedImage LoadScoredImage(const std::filesystem::path& path);
// A mask image: pixels with a non-zero first band (and not nodata) are valid.
PixelMask LoadMaskImage(const std::filesystem::path& path, int width, int height);

struct ImageEvalInputs {
  std::filesystem::path pred_dir, ref_dir;
  std::optional<std::filesystem::path> mask_dir;                     // <mask_dir>/<name> for every predicted image
  std::optional<std::filesystem::path> pred_features, ref_features;  // .npy, N x D each; both or neither
  // An LPIPS weights folder (eval/lpips.h, LoadLpipsNet): LPIPS per image and its mean.
  std::optional<std::filesystem::path> lpips_weights;
  // CW-SSIM per pyramid level too (eval/image_metrics.h, CwSsimLevels): its index and energy ratio per image and
  // their means, the diagnostic of a CW-SSIM that disagrees with PSNR and SSIM.
  bool cw_ssim_levels = false;
  // Embeddings computed here instead of read from files (not with pred_features): called for every scored
  // prediction and its reference, in name order, with the image and its validity (the pixels valid in both);
  // returns one feature vector, the same length for every call (e.g. a model worker's `embed`).
  std::function<std::vector<float>(const LoadedImage& image, const std::filesystem::path& path)> embed;
};

// The inputs of one folder pair, with a mask folder or none, and nothing else.
inline ImageEvalInputs FolderPair(std::filesystem::path pred, std::filesystem::path ref,
                                  std::optional<std::filesystem::path> mask = std::nullopt) {
  ImageEvalInputs in;
  in.pred_dir = std::move(pred);
  in.ref_dir = std::move(ref);
  in.mask_dir = std::move(mask);
  return in;
}

struct NamedImageScores {
  std::string name;
  ImageScores scores;
  std::optional<double> lpips;                   // with ImageEvalInputs::lpips_weights
  std::vector<CwSsimLevelScore> cw_ssim_levels;  // with ImageEvalInputs::cw_ssim_levels
};

struct ImageEvalReport {
  std::vector<NamedImageScores> images;  // sorted by name
  ImageScores mean;                      // mean of the per-image scores (NaN scores are left out)
  std::optional<double> mean_lpips;
  std::vector<CwSsimLevelScore> mean_cw_ssim_levels;  // per level, the means over the images (NaN left out)
  std::optional<double> fid_clip;                     // Frechet distance of the embeddings
  std::optional<double> cmmd;                         // scale * MMD^2 (CMMD)
  std::int64_t pred_features = 0, ref_features = 0;
};

// Reads and scores everything. Throws FileError naming the file for: an unreadable LPIPS weights folder (read
// first), an embedding of another length than the first (naming the image), an empty prediction folder, a
// predicted image without its reference (or mask), an unreadable image, sizes or band counts that differ, an image
// without a valid pixel, feature files of different dimensions or too few rows; Error when only one feature
// file is given, or feature files and `embed` both, or `embed` with fewer than 2 images.
ImageEvalReport EvaluateImageFolders(const ImageEvalInputs& inputs, const ImageMetricOptions& options = {},
                                     const MmdOptions& mmd = {});

// {"images": [{"name", "psnr_db", "psnr_hist_db", "ssim", "cw_ssim", "lpips"?, "cw_ssim_levels"?: [{"level",
// "index", "energy_ratio"}, ...], "valid_pixels"}, ...], "mean":
// {...},
//  "fid_clip"?, "cmmd"?}; non-finite numbers are written as null; keys not computed are absent.
nlohmann::json ToJson(const ImageEvalReport& report);
// One line: image count and the mean scores (and LPIPS, FID-CLIP, CMMD when computed).
std::string ToSummary(const ImageEvalReport& report);

}  // namespace satsplat::eval
