// Host side of the CUDA rasterizer (rasterizer_cuda.h): the checks of Render / RenderBackwardAdd, the surfels'
// and images' storage handed to rasterizer_cuda.cu as flat arrays, the camera as PairCamera, and the sums that
// the CPU backward takes in double on the host too (dL/db and DensifyStats), in the CPU's order.
#include "splat/rasterizer_cuda.h"

#include <algorithm>
#include <climits>
#include <cmath>
#include <cstddef>
#include <map>
#include <memory>
#include <mutex>
#include <stdexcept>
#include <string>
#include <vector>

#include "splat/raster_host.h"
#include "splat/rasterizer_cuda_kernels.h"

namespace satsplat::splat {

struct CudaRenderState::Impl {
  cuda_detail::DeviceStatePtr device;
};

CudaRenderState::CudaRenderState() : impl_(std::make_unique<Impl>()) {}
CudaRenderState::~CudaRenderState() = default;
CudaRenderState::CudaRenderState(CudaRenderState&&) noexcept = default;
CudaRenderState& CudaRenderState::operator=(CudaRenderState&&) noexcept = default;
std::size_t CudaRenderState::DeviceBytes() const {
  return impl_ != nullptr && impl_->device != nullptr ? cuda_detail::StateBytes(*impl_->device) : 0;
}

namespace {

using raster_host::kSumBlock;

void RequireDevice(const char* caller) {
  if (!CudaDeviceAvailable()) throw std::runtime_error(std::string(caller) + ": no CUDA device");
}

float* PlaneOrNull(Image<float>* img) { return img->data.empty() ? nullptr : img->data.data(); }
const float* PlaneOrNull(const Image<float>& img) { return img.empty() ? nullptr : img.data.data(); }

}  // namespace

bool CudaDeviceAvailable() {
  static const bool available = cuda_detail::DeviceAvailable();
  return available;
}

int CudaDeviceCount() {
  static const int count = cuda_detail::DeviceCount();
  return count;
}

RenderOutputs<float> RenderCuda(const Surfels<float>& surfels, const AffineCamera& camera,
                                const RenderOptions& options, CudaRenderState* state) {
  surfels.Check();
  camera.Check();
  // The kernels index the surfels' arrays with int (4 i for the quaternions, C i for the features).
  if (surfels.size() > kMaxCudaSurfels ||
      (surfels.channels() > 0 && surfels.size() > INT_MAX / surfels.channels()))
    throw std::invalid_argument("splat::RenderCuda: " + std::to_string(surfels.size()) +
                                " surfels are more than the device rasterizer indexes (" +
                                std::to_string(kMaxCudaSurfels) + ")");
  RequireDevice("splat::RenderCuda");
  CudaRenderState local;
  CudaRenderState& st = state != nullptr ? *state : local;
  if (st.impl() == nullptr) st = CudaRenderState();  // a moved-from state
  const int width = camera.width, height = camera.height, channels = surfels.channels();
  RenderOutputs<float> out;
  raster_host::AllocateOutputs(options, channels, height, width, &out);

  SurfelArrays arrays;
  arrays.count = surfels.size();
  arrays.channels = channels;
  arrays.means = surfels.means_in_tile.data();
  arrays.quats = surfels.quats.data();
  arrays.log_scales = surfels.log_scales.data();
  arrays.opacity_logits = surfels.opacity_logits.data();
  arrays.features = surfels.features.data();
  const OutputRequest request = raster_host::OutputRequestOf(options);
  ImagePointers<float> planes;
  planes.features = PlaneOrNull(&out.features);
  planes.depth = PlaneOrNull(&out.depth);
  planes.alpha = PlaneOrNull(&out.alpha);
  planes.normal = PlaneOrNull(&out.normal);
  planes.distortion = PlaneOrNull(&out.distortion);
  planes.median = PlaneOrNull(&out.median);
  cuda_detail::Forward(arrays, MakePairCamera<float>(camera, options.depth_measure), width, height, request,
                       planes, &st.impl()->device);
  return out;
}

void RenderBackwardCuda(const Surfels<float>& surfels, const AffineCamera& camera, const RenderOptions& options,
                        const CudaRenderState& state, const OutputGrads<float>& og, RenderGrads<float>* grads,
                        DensifyStats* stats) {
  const int n = surfels.size(), channels = surfels.channels();
  const int width = camera.width, height = camera.height;
  if (state.impl() == nullptr || state.impl()->device == nullptr) {
    throw std::invalid_argument("splat::RenderBackwardCuda: the state holds no forward");
  }
  const cuda_detail::DeviceState& device = *state.impl()->device;
  const cuda_detail::StateInfo info = cuda_detail::Info(device);
  if (!info.valid) {
    throw std::invalid_argument("splat::RenderBackwardCuda: the state's forward did not finish (it failed)");
  }
  if (info.count != n || info.channels != channels) {
    throw std::invalid_argument("splat::RenderBackwardCuda: state does not belong to these surfels");
  }
  if (info.width != width || info.height != height) {
    throw std::invalid_argument("splat::RenderBackwardCuda: state does not belong to this camera");
  }
  raster_host::CheckOutputGrads(og, channels, height, width, "splat::RenderBackwardCuda");
  if (!og.distortion.empty() && !info.distortion) {
    throw std::invalid_argument("splat::RenderBackwardCuda: distortion gradient without a distortion forward");
  }
  if (!og.features.empty() && !info.features) {
    throw std::invalid_argument("splat::RenderBackwardCuda: feature gradient without a features forward");
  }
  if (stats != nullptr && (static_cast<int>(stats->grad2d_norm_sum.size()) != n ||
                           static_cast<int>(stats->visible_count.size()) != n)) {
    throw std::invalid_argument("splat::RenderBackwardCuda: DensifyStats not sized to the surfel count");
  }
  RequireDevice("splat::RenderBackwardCuda");

  grads->surfels.Resize(n, channels);
  const std::size_t un = static_cast<std::size_t>(n);
  std::vector<float> grad_x0(2 * un);
  std::vector<int> entry_count(un);
  GradArrays out;
  out.means = grads->surfels.means_in_tile.data();
  out.quats = grads->surfels.quats.data();
  out.log_scales = grads->surfels.log_scales.data();
  out.opacity_logits = grads->surfels.opacity_logits.data();
  out.features = grads->surfels.features.data();
  out.grad_x0 = grad_x0.data();
  out.entry_count = entry_count.data();
  ImagePointers<const float> planes;
  planes.features = PlaneOrNull(og.features);
  planes.depth = PlaneOrNull(og.depth);
  planes.alpha = PlaneOrNull(og.alpha);
  planes.normal = PlaneOrNull(og.normal);
  planes.distortion = PlaneOrNull(og.distortion);
  planes.median = PlaneOrNull(og.median);
  cuda_detail::Backward(device, planes, options.deterministic, out);

  // dL/db = sum of dL/dx0 over the surfels in tiles: per block of kSumBlock surfels in index order, then the
  // blocks in order (RenderBackwardAdd's sums). The densification statistics on the way.
  const int blocks = (n + kSumBlock - 1) / kSumBlock;
  Eigen::Vector2d b = Eigen::Vector2d::Zero();
  for (int blk = 0; blk < blocks; ++blk) {
    double b0 = 0.0, b1 = 0.0;
    for (int i = blk * kSumBlock; i < std::min(n, (blk + 1) * kSumBlock); ++i) {
      if (entry_count[static_cast<std::size_t>(i)] == 0) continue;  // invisible: a zero gradient
      const double ax = static_cast<double>(grad_x0[2 * static_cast<std::size_t>(i)]);
      const double ay = static_cast<double>(grad_x0[2 * static_cast<std::size_t>(i) + 1]);
      b0 += ax;
      b1 += ay;
      if (stats != nullptr) {
        stats->grad2d_norm_sum[static_cast<std::size_t>(i)] += std::sqrt(ax * ax + ay * ay);
        stats->visible_count[static_cast<std::size_t>(i)] += 1;
      }
    }
    b[0] += b0;
    b[1] += b1;
  }
  grads->b = b;
}

namespace {

class Cuda final : public RasterBackend {
 public:
  explicit Cuda(int device) : device_(device) {}
  std::string name() const override { return "cuda:" + std::to_string(device_); }
  bool on_device() const override { return true; }
  int device() const override { return device_; }
  RenderOutputs<float> Render(const Surfels<float>& surfels, const AffineCamera& camera,
                              const RenderOptions& options, RenderState<float>* state) const override {
    cuda_detail::SelectDevice(device_);
    // The state's device buffers are reused when this backend filled it and nobody else holds them (a render
    // loop that keeps its state allocates once); otherwise a fresh one.
    std::shared_ptr<CudaRenderState> cuda_state;
    if (state->backend == this && state->device != nullptr && state->device.use_count() == 1) {
      cuda_state = std::static_pointer_cast<CudaRenderState>(state->device);
    } else {
      cuda_state = std::make_shared<CudaRenderState>();
    }
    RenderOutputs<float> out = RenderCuda(surfels, camera, options, cuda_state.get());
    state->device = std::move(cuda_state);
    return out;
  }
  void BackwardAdd(const Surfels<float>& surfels, const AffineCamera& camera, const RenderOptions& options,
                   const RenderState<float>& state, const OutputGrads<float>& output_grads,
                   Surfels<float>* grad_surfels, Eigen::Vector2d* grad_b, DensifyStats* stats) const override {
    if (state.device == nullptr) throw std::invalid_argument("splat::CudaBackend: the state holds no forward");
    raster_host::CheckGradTarget(*grad_surfels, surfels.size(), surfels.channels(), "splat::CudaBackend");
    cuda_detail::SelectDevice(device_);
    RenderGrads<float> g;
    RenderBackwardCuda(surfels, camera, options, *static_cast<const CudaRenderState*>(state.device.get()),
                       output_grads, &g, stats);
    grad_surfels->means_in_tile += g.surfels.means_in_tile;
    grad_surfels->quats += g.surfels.quats;
    grad_surfels->log_scales += g.surfels.log_scales;
    grad_surfels->opacity_logits += g.surfels.opacity_logits;
    grad_surfels->features += g.surfels.features;
    *grad_b += g.b;
  }
  std::size_t MemoryAvailableBytes() const override {
    cuda_detail::SelectDevice(device_);
    return cuda_detail::FreeDeviceBytes();
  }

 private:
  int device_;
};

}  // namespace

const RasterBackend& CudaBackend(int device) {
  if (device < 0 || device >= CudaDeviceCount()) {
    throw std::runtime_error("splat::CudaBackend: no CUDA device " + std::to_string(device) +
                             " (this process sees " + std::to_string(CudaDeviceCount()) + ")");
  }
  static std::mutex mutex;
  static std::map<int, std::unique_ptr<Cuda>> backends;
  const std::lock_guard<std::mutex> lock(mutex);
  auto& b = backends[device];
  if (b == nullptr) b = std::make_unique<Cuda>(device);
  return *b;
}

}  // namespace satsplat::splat
