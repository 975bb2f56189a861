#include "worker/backends.h"

#include <algorithm>
#include <cmath>
#include <opencv2/imgproc.hpp>
#include <opencv2/photo.hpp>

#include "util/error.h"
#include "worker/files.h"

namespace satsplat::worker {
namespace {

std::size_t Pixels(const io::Image& image) { return static_cast<std::size_t>(image.width) * image.height; }

// A band as a CV_32F matrix over the image's memory (no copy).
cv::Mat PlaneView(io::Image& image, int band) { return {image.height, image.width, CV_32F, image.plane(band)}; }
// The same, read-only: cv::Mat has no const view, so the pointer is cast and the matrix only read.
const cv::Mat ConstPlaneView(const io::Image& image, int band) {
  return {image.height, image.width, CV_32F, const_cast<float*>(image.plane(band))};
}

// The input's RGB, non-finite values as 0, clamped to [0, 1].
io::Image CleanRgb(const io::Image& input) {
  io::Image out(input.width, input.height, kRgbBands);
  for (int b = 0; b < kRgbBands; ++b) {
    const float* src = input.plane(b);
    float* dst = out.plane(b);
    for (std::size_t i = 0; i < Pixels(input); ++i)
      dst[i] = std::isfinite(src[i]) ? std::clamp(src[i], 0.f, 1.f) : 0.f;
  }
  return out;
}

class IdentityBackend : public Backend {
 public:
  std::string name() const override { return "identity"; }
  std::vector<Op> capabilities() const override { return {Op::kRefine}; }
  io::Image Refine(const io::Image& input, const Request&) override { return CleanRgb(input); }
};

class ClassicalBackend : public Backend {
 public:
  std::string name() const override { return "classical"; }
  // No depth: without a learned prior a monocular depth "proxy" (brightness, blur) is uncorrelated with height
  // on satellite views, and the Pearson term would pull geometry towards it. A run without depth maps trains
  // without the term, which is the honest choice.
  std::vector<Op> capabilities() const override { return {Op::kRefine, Op::kEmbed}; }
  io::Image Refine(const io::Image& input, const Request&) override { return ClassicalRepair(input); }
  std::vector<float> Embed(const io::Image& input, const Request&) override {
    return ColourLayoutDescriptor(input);
  }
};

}  // namespace

io::Image Backend::Refine(const io::Image&, const Request&) { Fail("backend '{}' cannot refine", name()); }
io::Image Backend::Depth(const io::Image&, const Request&) { Fail("backend '{}' cannot depth", name()); }
std::vector<float> Backend::Embed(const io::Image&, const Request&) { Fail("backend '{}' cannot embed", name()); }

void BackendRegistry::Add(const std::string& name, const std::string& description, BackendFactory factory) {
  for (const Entry& e : entries_)
    if (e.name == name) Fail("worker backend '{}' is registered twice", name);
  entries_.push_back({name, description, std::move(factory)});
}

std::unique_ptr<Backend> BackendRegistry::Make(const std::string& name, const BackendOptions& options) const {
  for (const Entry& e : entries_)
    if (e.name == name) return e.factory(options);
  std::string known;
  for (const Entry& e : entries_) known += (known.empty() ? "" : ", ") + e.name;
  Fail("unknown worker backend '{}'; known: {}", name, known);
}

std::vector<std::string> BackendRegistry::names() const {
  std::vector<std::string> out;
  for (const Entry& e : entries_) out.push_back(e.name);
  return out;
}

std::string BackendRegistry::Describe() const {
  std::string out;
  for (const Entry& e : entries_) out += (out.empty() ? "" : "; ") + e.name + ": " + e.description;
  return out;
}

BackendRegistry BuiltinBackends() {
  BackendRegistry r;
  r.Add("identity", "refine returns its input (the self-distillation control)",
        [](const BackendOptions&) { return std::make_unique<IdentityBackend>(); });
  r.Add("classical", "refine fills holes (inpainting) and denoises (bilateral filter); embed: colour layout",
        [](const BackendOptions&) { return std::make_unique<ClassicalBackend>(); });
  return r;
}

io::Image ClassicalRepair(const io::Image& input) {
  const std::vector<unsigned char> hole = HoleMask(input);
  const std::size_t holes = static_cast<std::size_t>(std::count(hole.begin(), hole.end(), 1));
  if (holes == Pixels(input)) Fail("the image is all holes: nothing to repair from");
  io::Image rgb = CleanRgb(input);
  if (holes > 0) {
    cv::Mat mask(input.height, input.width, CV_8U);
    for (std::size_t i = 0; i < hole.size(); ++i) mask.data[i] = hole[i] ? 255 : 0;
    for (int b = 0; b < kRgbBands; ++b) {
      cv::Mat plane = PlaneView(rgb, b), filled;
      cv::inpaint(plane, mask, filled, kClassicalInpaintRadiusPx, cv::INPAINT_NS);
      filled.copyTo(plane);
    }
  }
  std::vector<cv::Mat> planes;
  for (int b = 0; b < kRgbBands; ++b) planes.push_back(PlaneView(rgb, b));
  cv::Mat merged, smoothed;
  cv::merge(planes, merged);
  cv::bilateralFilter(merged, smoothed, kClassicalBilateralDiameterPx, kClassicalBilateralSigmaColor,
                      kClassicalBilateralSigmaSpacePx, cv::BORDER_REFLECT);
  std::vector<cv::Mat> out_planes;
  cv::split(smoothed, out_planes);
  for (int b = 0; b < kRgbBands; ++b) out_planes[b].copyTo(PlaneView(rgb, b));
  for (float& v : rgb.data) v = std::clamp(v, 0.f, 1.f);
  return rgb;
}

std::vector<float> ColourLayoutDescriptor(const io::Image& input) {
  const std::vector<unsigned char> hole = HoleMask(input);
  constexpr int kCells = kClassicalEmbedGrid * kClassicalEmbedGrid;
  std::vector<float> out(static_cast<std::size_t>(kCells) * kRgbBands * 2, 0.f);
  for (int cy = 0; cy < kClassicalEmbedGrid; ++cy) {
    for (int cx = 0; cx < kClassicalEmbedGrid; ++cx) {
      const int r0 = cy * input.height / kClassicalEmbedGrid, r1 = (cy + 1) * input.height / kClassicalEmbedGrid;
      const int c0 = cx * input.width / kClassicalEmbedGrid, c1 = (cx + 1) * input.width / kClassicalEmbedGrid;
      for (int b = 0; b < kRgbBands; ++b) {
        double sum = 0, sum2 = 0;
        int n = 0;
        for (int r = r0; r < r1; ++r) {
          for (int c = c0; c < c1; ++c) {
            if (hole[static_cast<std::size_t>(r) * input.width + c]) continue;
            const double v = input.at(b, r, c);
            sum += v;
            sum2 += v * v;
            ++n;
          }
        }
        const std::size_t at = (static_cast<std::size_t>(cy * kClassicalEmbedGrid + cx) * kRgbBands + b) * 2;
        if (n == 0) continue;
        const double mean = sum / n;
        out[at] = static_cast<float>(mean);
        out[at + 1] = static_cast<float>(std::sqrt(std::max(0.0, sum2 / n - mean * mean)));
      }
    }
  }
  return out;
}

io::Image ResizeImage(const io::Image& image, int width, int height) {
  SATSPLAT_CHECK(width > 0 && height > 0, "resize to an empty size {}x{}", width, height);
  if (image.width == width && image.height == height) return image;
  const bool shrink = width <= image.width && height <= image.height;
  io::Image out(width, height, image.bands);
  for (int b = 0; b < image.bands; ++b) {
    cv::Mat resized;
    cv::resize(ConstPlaneView(image, b), resized, cv::Size(width, height), 0, 0,
               shrink ? cv::INTER_AREA : cv::INTER_LINEAR);
    resized.copyTo(PlaneView(out, b));
  }
  return out;
}

}  // namespace satsplat::worker
