#pragma once
// The host executor of the device kernels written over an executor (src/optim/loss_kernels.h, densify_kernels.h,
// src/splat/image_formation_kernels.h's glue; tests/splat/host_raster_executor.h adds the renders).
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <type_traits>
#include <vector>

namespace satsplat::testing {

// loss_kernels.h's and densify_kernels.h's executor on the host: f(i) for every i in order, per-row sums in order,
// sequential scans; the kernels' code as the device runs it, where there is no device.
class HostExecutor {
 public:
  template <class F>
  void Launch(long long n, const F& f) {
    ++launches;
    for (long long i = 0; i < n; ++i) f(i);
  }
  double Sum(const double* values, long long n, long long width) {
    double total = 0.0;
    for (long long row = 0; row * width < n; ++row) {
      double part = 0.0;
      for (long long i = row * width; i < std::min(n, (row + 1) * width); ++i) part += values[i];
      total += part;
    }
    return total;
  }
  double* Values(std::size_t n) { return Grow(values_, n); }
  float* Planes(std::size_t n) { return Grow(planes_, n); }
  float* Grads(std::size_t n) { return Grow(grads_, n); }
  float* Filter(std::size_t n) { return Grow(filter_, n); }
  void Upload(float* dst, const float* host, std::size_t n) { std::copy(host, host + n, dst); }
  void Zero(float* p, std::size_t n) { std::fill(p, p + n, 0.0f); }
  void ExclusiveScan(const int* in, long long* out, long long n) {
    long long sum = 0;
    for (long long i = 0; i < n; ++i) {
      out[i] = sum;
      sum += in[i];
    }
  }
  template <typename T>
  T Read(const T* p) {
    return *p;
  }
  // The finite values' range; false when there is none.
  bool FiniteRange(const float* v, long long n, double* lo, double* hi) {
    bool any = false;
    for (long long i = 0; i < n; ++i) {
      const double d = static_cast<double>(v[i]);
      if (!std::isfinite(d)) continue;
      *lo = any ? std::min(*lo, d) : d;
      *hi = any ? std::max(*hi, d) : d;
      any = true;
    }
    return any;
  }
  // A buffer of the executor's memory: grows (filled with NaN, like the scratch) and keeps its data pointer.
  template <typename T>
  class Buffer {
   public:
    T* Get(std::size_t n) { return Grow(v_, n); }
    T* data() const { return const_cast<T*>(v_.data()); }

   private:
    std::vector<T> v_;
  };

  int launches = 0;

 private:
  // The buffer at its new size filled with NaN (-1 for integers): a kernel that reads what no kernel wrote shows
  // up.
  template <typename T>
  static T* Grow(std::vector<T>& v, std::size_t n) {
    if (v.size() < n) {
      if constexpr (std::is_floating_point_v<T>) {
        v.assign(n, static_cast<T>(std::nan("")));
      } else {
        v.assign(n, static_cast<T>(-1));  // integers: a value no kernel's count or flag writes
      }
    }
    return v.data();
  }
  std::vector<double> values_;
  std::vector<float> planes_, grads_, filter_;
};

}  // namespace satsplat::testing

namespace satsplat::optim::testing {
using satsplat::testing::HostExecutor;
}  // namespace satsplat::optim::testing
