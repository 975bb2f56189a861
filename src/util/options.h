#pragma once
// Options that validate themselves (after COLMAP's Options::Check): each options struct checks its own fields
// in Check() with these macros, which name the field and print its value; a struct that holds another calls
// SATSPLAT_CHECK_NESTED, which prefixes the inner field names, so that the error names the full configuration
// key ("configuration key 'optimise.weights.ssim' must be in [0, 1], got 1.5"). The job configuration's table
// (jobs/config.cc) only binds keys to fields; the ranges live here, in one place.

#include <fmt/format.h>

#include <string>
#include <utility>

#include "util/error.h"

namespace satsplat {

class OptionError : public Error {
 public:
  // `joint`: the check involves several keys (a range of two bounds, a multiple of another key), so a single
  // key's assignment cannot be judged alone; the whole configuration's Check() reports it.
  OptionError(std::string key, std::string problem, bool joint = false)
      : Error(fmt::format("configuration key '{}' {}", key, problem)),
        key_(std::move(key)),
        problem_(std::move(problem)),
        joint_(joint) {}
  const std::string& key() const { return key_; }
  const std::string& problem() const { return problem_; }
  bool joint() const { return joint_; }
  OptionError WithPrefix(const std::string& prefix) const { return {prefix + "." + key_, problem_, joint_}; }

 private:
  std::string key_, problem_;
  bool joint_;
};

// Runs check() and rethrows its OptionError with the field names prefixed by `prefix`.
template <typename F>
void CheckNestedOptions(const char* prefix, F&& check) {
  try {
    check();
  } catch (const OptionError& e) {
    throw e.WithPrefix(prefix);
  }
}

}  // namespace satsplat

// `field` must satisfy `cond`; the message is "<requirement>, got <value>".
#define SATSPLAT_CHECK_OPTION(cond, field, requirement)                                                  \
  do {                                                                                                   \
    if (!(cond)) throw ::satsplat::OptionError(#field, ::fmt::format("{}, got {}", requirement, field)); \
  } while (false)
// A check of several fields together, named after `field` (see OptionError::joint).
#define SATSPLAT_CHECK_OPTIONS_AGREE(cond, field, requirement)                                                \
  do {                                                                                                        \
    if (!(cond))                                                                                              \
      throw ::satsplat::OptionError(#field, ::fmt::format("{}, got {}", requirement, field), /*joint=*/true); \
  } while (false)
// Closed range [lo, hi]; NaN fails.
#define SATSPLAT_CHECK_OPTION_RANGE(field, lo, hi) \
  SATSPLAT_CHECK_OPTION((field) >= (lo) && (field) <= (hi), field, ::fmt::format("must be in [{}, {}]", lo, hi))
#define SATSPLAT_CHECK_OPTION_GE(field, lo) \
  SATSPLAT_CHECK_OPTION((field) >= (lo), field, ::fmt::format("must be >= {}", lo))
#define SATSPLAT_CHECK_OPTION_GT(field, lo) \
  SATSPLAT_CHECK_OPTION((field) > (lo), field, ::fmt::format("must be > {}", lo))
// Finite and >= lo (a weight, a threshold without an upper bound).
#define SATSPLAT_CHECK_OPTION_FINITE_GE(field, lo)                              \
  SATSPLAT_CHECK_OPTION(std::isfinite(double(field)) && (field) >= (lo), field, \
                        ::fmt::format("must be finite and >= {}", lo))
// sub.Check(), with sub's field names prefixed by "sub.".
#define SATSPLAT_CHECK_NESTED(sub) ::satsplat::CheckNestedOptions(#sub, [&] { (sub).Check(); })
