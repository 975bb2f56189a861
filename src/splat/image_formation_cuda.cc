// CudaSatelliteView (image_formation_cuda.h): the host data copied into device buffers,
// image_formation_kernels.h's sequence on the CUDA executor, the results copied back.
#include "splat/image_formation_cuda.h"

#include <cstddef>
#include <stdexcept>
#include <string>

#include "splat/image_formation_kernels.h"
#include "splat/raster_executor_cuda.h"
#include "splat/raster_host.h"
#include "splat/rasterizer_cuda.h"

namespace satsplat::splat {

namespace {

using cuda_detail::CopyBytes;
using cuda_detail::CudaBuffer;
using cuda_detail::CudaRasterExecutor;

template <typename T>
void ToDevice(CudaBuffer<T>* buf, const T* host, std::size_t n) {
  CopyBytes(buf->Get(n), host, n * sizeof(T));
}

Image<float> FromDevice(const float* device, int channels, int height, int width) {
  Image<float> img(channels, height, width);
  CopyBytes(img.data.data(), device, img.data.size() * sizeof(float));
  return img;
}

// A surfel array (or its gradient) in one device buffer: means, quats, log_scales, logits, features.
struct DeviceSurfels {
  CudaBuffer<float> data;
  int count = 0, channels = 0;
  float* Upload(const Surfels<float>& s) {
    count = s.size();
    channels = s.channels();
    const std::size_t n = static_cast<std::size_t>(count), c = static_cast<std::size_t>(channels);
    float* p = data.Get(n * (10 + c));
    CopyBytes(p, s.means_in_tile.data(), 3 * n * sizeof(float));
    CopyBytes(p + 3 * n, s.quats.data(), 4 * n * sizeof(float));
    CopyBytes(p + 7 * n, s.log_scales.data(), 2 * n * sizeof(float));
    CopyBytes(p + 9 * n, s.opacity_logits.data(), n * sizeof(float));
    CopyBytes(p + 10 * n, s.features.data(), n * c * sizeof(float));
    return p;
  }
  void Download(Surfels<float>* s) const {
    const std::size_t n = static_cast<std::size_t>(count), c = static_cast<std::size_t>(channels);
    const float* p = data.data();
    CopyBytes(s->means_in_tile.data(), p, 3 * n * sizeof(float));
    CopyBytes(s->quats.data(), p + 3 * n, 4 * n * sizeof(float));
    CopyBytes(s->log_scales.data(), p + 7 * n, 2 * n * sizeof(float));
    CopyBytes(s->opacity_logits.data(), p + 9 * n, n * sizeof(float));
    CopyBytes(s->features.data(), p + 10 * n, n * c * sizeof(float));
  }
  SurfelArrays Arrays() const {
    const std::size_t n = static_cast<std::size_t>(count);
    const float* p = data.data();
    return {count, channels, p, p + 3 * n, p + 7 * n, p + 9 * n, p + 10 * n};
  }
  GradArrays Grads() const {
    const std::size_t n = static_cast<std::size_t>(count);
    float* p = data.data();
    return {p, p + 3 * n, p + 7 * n, p + 9 * n, p + 10 * n, nullptr, nullptr};
  }
};

}  // namespace

struct CudaSatelliteView::Impl {
  int device = 0;
  CudaRasterExecutor ex;
  SatelliteViewOn<CudaRasterExecutor> view;
  DeviceSurfels surfels, grads;
  CudaBuffer<float> grad_rendered, grad_visibility, geometry[4];
  CudaBuffer<double> norm_sum;
  CudaBuffer<int> visible_count;
};

CudaSatelliteView::CudaSatelliteView(int device) : impl_(std::make_unique<Impl>()) {
  if (device < 0 || device >= CudaDeviceCount()) {
    throw std::runtime_error("splat::CudaSatelliteView: no CUDA device " + std::to_string(device));
  }
  impl_->device = device;
}

CudaSatelliteView::~CudaSatelliteView() {
  // The buffers go back to their own device (the rasterizer's block cache files them under the current one).
  try {
    if (impl_ != nullptr) cuda_detail::SelectDevice(impl_->device);
  } catch (...) {  // a destructor does not throw; the device's failure surfaced on the calls before
  }
}

SatelliteView<float> CudaSatelliteView::Render(const Surfels<float>& surfels, const AffineCamera& main,
                                               const AffineCamera& sun, const Radiometry& radiometry,
                                               const ImageFormationOptions& options) {
  surfels.Check();
  main.Check();
  sun.Check();
  Impl& m = *impl_;
  cuda_detail::SelectDevice(m.device);
  m.surfels.Upload(surfels);
  RenderSatelliteViewOn(m.ex, m.surfels.Arrays(), main, sun, radiometry, options, &m.view);
  const SatelliteViewOn<CudaRasterExecutor>& d = m.view;
  const int h = main.height, w = main.width;
  const AffineCamera& sr = d.sun_rendered;
  SatelliteView<float> v;
  v.sun_rendered = sr;
  v.rendered = FromDevice(d.rendered.data(), 3, h, w);
  v.albedo = FromDevice(d.features.data(), kAlbedoChannels, h, w);
  v.altitude = FromDevice(d.altitude.data(), 1, h, w);
  v.alpha = FromDevice(d.alpha.data(), 1, h, w);
  v.sun_altitude = FromDevice(d.sun_altitude.data(), 1, sr.height, sr.width);
  v.sun_alpha = FromDevice(d.sun_alpha.data(), 1, sr.height, sr.width);
  v.sun_pixel = FromDevice(d.sun_pixel.data(), 2, h, w);
  v.sun_altitude_at_pixel = FromDevice(d.sun_altitude_at_pixel.data(), 1, h, w);
  v.visibility = FromDevice(d.visibility.data(), 1, h, w);
  if (options.geometry_outputs) {
    v.main_geometry.depth = FromDevice(d.depth.data(), 1, h, w);
    v.main_geometry.alpha = FromDevice(d.alpha.data(), 1, h, w);
    v.main_geometry.normal = FromDevice(d.normal.data(), 3, h, w);
    v.main_geometry.distortion = FromDevice(d.distortion.data(), 1, h, w);
  }
  return v;
}

void CudaSatelliteView::BackwardAdd(const Surfels<float>& surfels, const Radiometry& radiometry,
                                    const ImageFormationOptions& options, const Image<float>& grad_rendered,
                                    const Image<float>& grad_visibility, SatelliteViewGrads<float>* grads,
                                    DensifyStats* stats, const OutputGrads<float>* main_output_grads) {
  Impl& m = *impl_;
  const char* who = "splat::CudaSatelliteView";
  if (m.surfels.count != surfels.size() || m.surfels.channels != surfels.channels()) {
    throw std::invalid_argument(std::string(who) + ": the surfels are not the last Render's");
  }
  raster_host::CheckGradTarget(grads->surfels, surfels.size(), surfels.channels(), who);
  const int h = m.view.main.height, w = m.view.main.width;
  const std::size_t npix = static_cast<std::size_t>(h) * w;
  if (grad_rendered.channels != 3 || grad_rendered.height != h || grad_rendered.width != w) {
    throw std::invalid_argument(std::string(who) + ": dL/dR must be 3 x H x W of the main view");
  }
  if (!grad_visibility.empty() && grad_visibility.data.size() != npix) {
    throw std::invalid_argument(std::string(who) + ": dL/dV must be 1 x H x W of the main view or empty");
  }
  if (stats != nullptr && (stats->grad2d_norm_sum.size() != static_cast<std::size_t>(surfels.size()) ||
                           stats->visible_count.size() != static_cast<std::size_t>(surfels.size()))) {
    throw std::invalid_argument(std::string(who) + ": DensifyStats not sized to the surfel count");
  }
  cuda_detail::SelectDevice(m.device);
  m.grads.Upload(grads->surfels);
  ToDevice(&m.grad_rendered, grad_rendered.data.data(), grad_rendered.data.size());
  const float* gv = nullptr;
  if (!grad_visibility.empty()) {
    ToDevice(&m.grad_visibility, grad_visibility.data.data(), npix);
    gv = m.grad_visibility.data();
  }
  ImagePointers<const float> geometry;
  if (main_output_grads != nullptr) {
    raster_host::CheckOutputGrads(*main_output_grads, surfels.channels(), h, w, who);
    const Image<float>* planes[4] = {&main_output_grads->depth, &main_output_grads->alpha,
                                     &main_output_grads->normal, &main_output_grads->distortion};
    const float* device[4] = {nullptr, nullptr, nullptr, nullptr};
    for (int k = 0; k < 4; ++k) {
      if (planes[k]->empty()) continue;
      ToDevice(&m.geometry[k], planes[k]->data.data(), planes[k]->data.size());
      device[k] = m.geometry[k].data();
    }
    geometry.depth = device[0];
    geometry.alpha = device[1];
    geometry.normal = device[2];
    geometry.distortion = device[3];
  }
  DensifyStatArrays ds;
  if (stats != nullptr) {
    const std::size_t n = stats->grad2d_norm_sum.size();
    ToDevice(&m.norm_sum, stats->grad2d_norm_sum.data(), n);
    ToDevice(&m.visible_count, stats->visible_count.data(), n);
    ds = {m.norm_sum.data(), m.visible_count.data()};
  }
  const SatelliteViewSums sums = RenderSatelliteViewBackwardAddOn(
      m.ex, m.surfels.Arrays(), radiometry, options, m.view, m.grad_rendered.data(), gv,
      main_output_grads != nullptr ? &geometry : nullptr, m.grads.Grads(), stats != nullptr ? &ds : nullptr);
  m.grads.Download(&grads->surfels);
  if (stats != nullptr) {
    CopyBytes(stats->grad2d_norm_sum.data(), m.norm_sum.data(), stats->grad2d_norm_sum.size() * sizeof(double));
    CopyBytes(stats->visible_count.data(), m.visible_count.data(), stats->visible_count.size() * sizeof(int));
  }
  grads->gain = sums.gain;
  grads->bias = sums.bias;
  grads->ambient = sums.ambient;
  grads->b_main = sums.b_main;
  grads->b_sun = sums.b_sun;
}

}  // namespace satsplat::splat
