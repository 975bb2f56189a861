#pragma once
// Seeded random numbers. Every random choice in satsplat flows from an explicit seed so runs are reproducible;
// the generator state can be saved and restored (checkpoints).

#include <cstdint>
#include <random>
#include <string>

namespace satsplat {

class Rng {
 public:
  explicit Rng(std::uint64_t seed) : engine_(seed) {}

  double Uniform(double lo, double hi) { return std::uniform_real_distribution<double>(lo, hi)(engine_); }
  double Normal(double mean, double stddev) { return std::normal_distribution<double>(mean, stddev)(engine_); }
  // Uniform integer in [lo, hi].
  std::int64_t Integer(std::int64_t lo, std::int64_t hi) {
    return std::uniform_int_distribution<std::int64_t>(lo, hi)(engine_);
  }
  std::mt19937_64& engine() { return engine_; }

  // Textual state for checkpoints.
  std::string State() const;
  void SetState(const std::string& state);

 private:
  std::mt19937_64 engine_;
};

}  // namespace satsplat
