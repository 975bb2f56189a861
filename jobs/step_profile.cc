#include "jobs/step_profile.h"

#include <fmt/format.h>

#include <utility>
#include <vector>

namespace satsplat::jobs {
namespace {

std::vector<std::pair<const char*, double>> Phases(const optim::StepTimes& t) {
  return {{"render", t.render}, {"losses", t.losses}, {"backward", t.backward}, {"geometry", t.geometry},
          {"refine", t.refine}, {"update", t.update}, {"densify", t.densify}};
}

}  // namespace

std::string StepProfile::Line() const {
  if (steps_ == 0) return {};
  const double total = sum_.Total();
  std::string s = fmt::format("per step {:.1f} ms:", 1e3 * total / steps_);
  for (const auto& [name, seconds] : Phases(sum_)) {
    s += fmt::format(" {} {:.1f} ({:.0f} %),", name, 1e3 * seconds / steps_,
                     total > 0 ? 100 * seconds / total : 0.0);
  }
  s.pop_back();
  return s + fmt::format(" over {} steps", steps_);
}

nlohmann::json StepProfile::ToJson() const {
  nlohmann::json ms = {{"total", steps_ > 0 ? 1e3 * sum_.Total() / steps_ : 0.0}};
  for (const auto& [name, seconds] : Phases(sum_)) ms[name] = steps_ > 0 ? 1e3 * seconds / steps_ : 0.0;
  return {{"steps", steps_}, {"ms_per_step", ms}};
}

}  // namespace satsplat::jobs
