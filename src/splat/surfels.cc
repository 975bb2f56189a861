#include "splat/surfels.h"

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <stdexcept>
#include <string>
#include <type_traits>

namespace satsplat::splat {
namespace {

// Values per thread below which the finiteness check runs on one thread.
constexpr std::ptrdiff_t kMinParallelValues = std::ptrdiff_t(1) << 16;

// True when none of the n values is Inf or NaN: an all-ones exponent, tested on the bits (a loop that
// vectorises, unlike std::isfinite per value), on the threads for large arrays. Called for every render.
template <typename T>
bool AllFinite(const T* v, std::ptrdiff_t n) {
  using U = std::conditional_t<sizeof(T) == 4, std::uint32_t, std::uint64_t>;
  constexpr U kExponent = sizeof(T) == 4 ? U(0x7f800000u) : U(0x7ff0000000000000ull);
  int bad = 0;
#pragma omp parallel for schedule(static) reduction(| : bad) if (n >= 2 * kMinParallelValues)
  for (std::ptrdiff_t i = 0; i < n; ++i) {
    U u;
    std::memcpy(&u, v + i, sizeof u);
    bad |= (u & kExponent) == kExponent ? 1 : 0;
  }
  return bad == 0;
}

// Values per block of ZeroFill on the threads.
constexpr std::ptrdiff_t kZeroBlock = std::ptrdiff_t(1) << 15;

template <typename T>
void ZeroFill(T* v, std::ptrdiff_t n) {
  const std::ptrdiff_t blocks = (n + kZeroBlock - 1) / kZeroBlock;
#pragma omp parallel for schedule(static) if (n >= 2 * kMinParallelValues)
  for (std::ptrdiff_t b = 0; b < blocks; ++b) {
    const std::ptrdiff_t lo = b * kZeroBlock, hi = std::min(n, lo + kZeroBlock);
    std::fill(v + lo, v + hi, T(0));
  }
}

template <typename M>
bool AllFinite(const M& m) {
  return AllFinite(m.data(), static_cast<std::ptrdiff_t>(m.size()));
}

}  // namespace

template <typename T>
void Surfels<T>::Resize(int count, int channels) {
  means_in_tile.resize(count, 3);
  quats.resize(count, 4);
  log_scales.resize(count, 2);
  opacity_logits.resize(count);
  features.resize(count, channels);
}

template <typename T>
void Surfels<T>::SetZero() {
  // On the threads for large models (a gradient is zeroed a few times a training step).
  ZeroFill(means_in_tile.data(), means_in_tile.size());
  ZeroFill(quats.data(), quats.size());
  ZeroFill(log_scales.data(), log_scales.size());
  ZeroFill(opacity_logits.data(), opacity_logits.size());
  ZeroFill(features.data(), features.size());
}

template <typename T>
void Surfels<T>::Check() const {
  const Eigen::Index n = means_in_tile.rows();
  if (quats.rows() != n || log_scales.rows() != n || opacity_logits.rows() != n || features.rows() != n) {
    throw std::invalid_argument(
        "splat::Surfels: attribute arrays disagree in length (means " + std::to_string(n) + ", quats " +
        std::to_string(quats.rows()) + ", log_scales " + std::to_string(log_scales.rows()) + ", opacity_logits " +
        std::to_string(opacity_logits.rows()) + ", features " + std::to_string(features.rows()) + ")");
  }
  if (!AllFinite(means_in_tile) || !AllFinite(quats) || !AllFinite(log_scales) || !AllFinite(opacity_logits) ||
      !AllFinite(features)) {
    throw std::invalid_argument("splat::Surfels: non-finite parameter value");
  }
}

template struct Surfels<float>;
template struct Surfels<double>;

}  // namespace satsplat::splat
