// satsplat eval dsm --pred P.tif --gt G.tif [--gt-txt T.txt] [--cls C.tif] [--json R.json] [--out-dir DIR] ...
// satsplat eval images --pred DIR --ref DIR [--json R.json] [--mask DIR] [--lpips DIR] [--pred-features P.npy ...]
//                      [--embed-worker CMD [--embed-model DIR]]

#include <CLI/CLI.hpp>
#include <filesystem>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <optional>

#include "commands/commands.h"
#include "commands/worker_options.h"
#include "eval/dsm_eval.h"
#include "eval/image_eval.h"
#include "util/atomic_file.h"
#include "util/temp_dir.h"
#include "worker/files.h"

namespace satsplat::cli {
namespace fs = std::filesystem;

namespace {

struct DsmArgs {
  std::string pred, gt, gt_txt, cls, json, out_dir;
  bool no_png = false;
  eval::DsmScoreOptions options;
  bool no_subpixel = false;
};

void RunEvalDsm(const DsmArgs& a) {
  eval::DsmEvalInputs in;
  in.pred = a.pred;
  in.gt = a.gt;
  if (!a.gt_txt.empty()) in.gt_txt = fs::path(a.gt_txt);
  if (!a.cls.empty()) in.cls = fs::path(a.cls);
  eval::DsmScoreOptions options = a.options;
  options.subpixel = !a.no_subpixel;

  const eval::DsmReport report = eval::EvaluateDsmFiles(in, options);
  nlohmann::json j = eval::ToJson(report);
  std::string text = eval::ToText(report);
  if (!a.no_png) {
    fs::path dir = a.out_dir;
    if (dir.empty()) dir = fs::path(a.json.empty() ? a.pred : a.json).parent_path();
    if (dir.empty()) dir = ".";
    const eval::DsmQuicklookPaths png = eval::WriteDsmQuicklooks(report, dir, fs::path(a.pred).stem().string());
    j["quicklooks"] = {{"error_png", png.error_png.string()}, {"dsm_png", png.dsm_png.string()}};
    text += "  quicklooks " + png.error_png.string() + ", " + png.dsm_png.string() + "\n";
  } else {
    j["quicklooks"] = nullptr;
  }
  if (!a.json.empty()) {
    WriteTextAtomically(a.json, j.dump(2) + "\n");
    text += "  report     " + a.json + "\n";
  }
  std::cout << text;
}

struct ImagesArgs {
  std::string pred, ref, json, mask, pred_features, ref_features, lpips;
  std::string embed_worker, embed_model, embed_log;
  int gpu = -1;
  double request_timeout_s = worker::kDefaultRequestTimeoutSeconds;
  bool unbiased_mmd = false;
  bool cw_ssim_levels = false;
};

// A worker's `embed` of a scored image: the protocol input is its RGB (grey repeated) and an alpha of its valid
// pixels, written in `scratch` and removed after.
std::vector<float> EmbedThroughWorker(worker::WorkerClient& client, const eval::LoadedImage& image,
                                      const fs::path& path, const fs::path& scratch) {
  const io::Image& im = image.image;
  if (im.bands != 1 && im.bands != 3)
    FailFile(path.string(), "has {} colour bands; embed takes grey or RGB", im.bands);
  io::Image input(im.width, im.height, worker::kRgbAlphaBands);
  const std::size_t n = static_cast<std::size_t>(im.width) * im.height;
  for (int b = 0; b < worker::kRgbBands; ++b) std::copy_n(im.plane(im.bands == 1 ? 0 : b), n, input.plane(b));
  for (std::size_t i = 0; i < n; ++i) input.plane(worker::kRgbBands)[i] = image.valid[i] ? 1.0f : 0.0f;
  const fs::path in = scratch / "input.tif", out = scratch / "embedding.npy";
  worker::WriteImage(in, input);
  std::vector<float> features = client.Embed(in, out).features;
  fs::remove(in);
  fs::remove(out);
  return features;
}

void RunEvalImages(const ImagesArgs& a) {
  eval::ImageEvalInputs in;
  in.pred_dir = a.pred;
  in.ref_dir = a.ref;
  if (!a.mask.empty()) in.mask_dir = fs::path(a.mask);
  if (!a.pred_features.empty()) in.pred_features = fs::path(a.pred_features);
  if (!a.ref_features.empty()) in.ref_features = fs::path(a.ref_features);
  if (!a.lpips.empty()) in.lpips_weights = fs::path(a.lpips);
  in.cw_ssim_levels = a.cw_ssim_levels;
  eval::MmdOptions mmd;
  if (a.unbiased_mmd) mmd.estimator = eval::MmdEstimator::kUnbiased;
  std::unique_ptr<worker::WorkerClient> client;
  std::optional<ScopedDir> scratch;
  if (!a.embed_worker.empty()) {
    if (!a.pred_features.empty() || !a.ref_features.empty()) {
      Fail("eval images: --embed-worker computes the embeddings; it goes without --pred-features/--ref-features");
    }
    client = std::make_unique<worker::WorkerClient>(
        CommandWorkerOptions(a.embed_worker, "--embed-worker", a.embed_model, a.embed_log, a.request_timeout_s,
                             worker::Op::kEmbed, a.gpu));
    client->Start();  // before any image: a worker that cannot start or cannot 'embed' fails here
    scratch.emplace(UniqueTempPath("satsplat_embed"));
    in.embed = [&](const eval::LoadedImage& image, const fs::path& path) {
      return EmbedThroughWorker(*client, image, path, scratch->path());
    };
  }
  const eval::ImageEvalReport report = eval::EvaluateImageFolders(in, {}, mmd);
  if (client) client->Shutdown();
  std::string line = eval::ToSummary(report);
  if (!a.json.empty()) {
    WriteTextAtomically(a.json, eval::ToJson(report).dump(2) + "\n");
    line += "; report " + a.json;
  }
  std::cout << line << "\n";
}

}  // namespace

void RegisterEvalCommand(CLI::App& app) {
  CLI::App* ev = app.add_subcommand("eval", "Score reconstructions against ground truth");
  ev->require_subcommand(1);
  CLI::App* dsm = ev->add_subcommand(
      "dsm",
      "DSM against a ground-truth DSM: MAE_reg (paper eq. maereg_fixed: best 3D offset, errors clipped to "
      "+-10 m), unregistered MAE, RMSE, median, completeness, the building subset and the Sat-NeRF/EOGS (dsmr) "
      "score; a text summary on stdout, JSON with --json, an error map and a shaded-relief PNG. See "
      "docs/eval.md.");
  auto a = std::make_shared<DsmArgs>();
  dsm->add_option("--pred", a->pred, "Predicted DSM (GeoTIFF or any GDAL raster with a geotransform and CRS)")
      ->required();
  dsm->add_option("--gt", a->gt, "Ground-truth DSM (e.g. DFC2019 <AOI>_DSM.tif)")->required();
  dsm->add_option(
      "--gt-txt", a->gt_txt,
      "DFC2019 <AOI>_DSM.txt (easting northing size gsd of the lower-left corner): the evaluation box; "
      "default: the whole ground-truth raster");
  dsm->add_option("--cls", a->cls,
                  "LAS class raster (DFC2019 <AOI>_CLS.tif): water (9) is masked out, buildings (6) scored apart");
  dsm->add_option("--json", a->json, "Write the report as JSON here (atomically)");
  dsm->add_option("--out-dir", a->out_dir,
                  "Folder for <pred stem>_error.png and <pred stem>_dsm.png; default: beside the JSON, or beside "
                  "the prediction without --json");
  dsm->add_flag("--no-png", a->no_png, "Do not write the quicklook PNGs");
  dsm->add_option("--clip", a->options.error_clip_m, "Clip errors to +-this many metres (paper: 10)")
      ->capture_default_str();
  dsm->add_option("--search-radius", a->options.search_radius_m, "Horizontal registration search radius, metres")
      ->capture_default_str();
  dsm->add_option("--completeness-threshold", a->options.completeness_threshold_m,
                  "A pixel is complete when its registered error is under this many metres")
      ->capture_default_str();
  dsm->add_flag("--no-subpixel", a->no_subpixel, "Integer-pixel horizontal registration only");
  dsm->add_flag("--buildings-own-offset", a->options.buildings_own_offset,
                "Register the building subset on its own instead of using the scene's offset");
  dsm->add_option("--near-building", a->options.near_building_m,
                  "Score non-building pixels within this many metres of a building apart (0: off)")
      ->capture_default_str();
  dsm->callback([a] { RunEvalDsm(*a); });

  CLI::App* images = ev->add_subcommand(
      "images",
      "Rendered images against reference images, paired by file name: PSNR, PSNR after histogram matching, "
      "SSIM and CW-SSIM per image and averaged; LPIPS with --lpips; FID-CLIP and CMMD from embedding files. A "
      "one-line summary on "
      "stdout, JSON with --json. See docs/eval.md.");
  auto ia = std::make_shared<ImagesArgs>();
  images->add_option("--pred", ia->pred, "Folder of predicted images (PNG 8/16-bit or GeoTIFF)")->required();
  images->add_option("--ref", ia->ref, "Folder of reference images with the same file names")->required();
  images->add_option("--json", ia->json, "Write the report as JSON here (atomically)");
  images->add_option("--mask", ia->mask,
                     "Folder of masks with the same file names: pixels with a non-zero first band are scored");
  images->add_option("--pred-features", ia->pred_features,
                     "Embeddings of the predicted images (.npy, N x D float32/float64): FID-CLIP and CMMD");
  images->add_option("--ref-features", ia->ref_features, "Embeddings of the reference images (.npy, M x D)");
  images->add_option("--lpips", ia->lpips,
                     "LPIPS (AlexNet, v0.1) with the weights in this folder (written by python -m "
                     "satsplat_worker.lpips_weights; docs/eval.md)");
  images->add_option("--embed-worker", ia->embed_worker,
                     "A model worker with the 'embed' op (e.g. \"python -m satsplat_worker --backend clip\"): "
                     "FID-CLIP and CMMD from its embeddings of every scored prediction and reference");
  images->add_flag("--cw-ssim-levels", ia->cw_ssim_levels,
                   "Also CW-SSIM per pyramid level with the energy ratio pred / ref (JSON; docs/eval.md)");
  images->add_option("--embed-model", ia->embed_model, "The embed worker's model folder (passed as --model DIR)");
  images->add_option("--embed-log", ia->embed_log, "Append the embed worker's stderr to this file");
  images->add_option("--gpu", ia->gpu, "GPU for the embed worker (its CUDA_VISIBLE_DEVICES; -1: none set)")
      ->default_val(-1);
  images->add_option("--request-timeout", ia->request_timeout_s, "Seconds one image may take in the embed worker")
      ->default_val(worker::kDefaultRequestTimeoutSeconds)
      ->check(CLI::PositiveNumber);
  images->add_flag("--unbiased-mmd", ia->unbiased_mmd,
                   "CMMD with the unbiased MMD estimator (default: the biased one, as CMMD's code computes it)");
  images->callback([ia] { RunEvalImages(*ia); });
}

}  // namespace satsplat::cli
