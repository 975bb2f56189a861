#pragma once
// The step profile of a training stage: the wall time of each phase of the trainer's step (optim::StepTimes),
// summed over the steps a run took, logged at the end of the stage and written to its summary.

#include <nlohmann/json.hpp>
#include <string>

#include "optim/trainer.h"

namespace satsplat::jobs {

class StepProfile {
 public:
  void Add(const optim::StepTimes& t) {
    sum_ += t;
    ++steps_;
  }
  int steps() const { return steps_; }
  // "per step 412.3 ms: render 120.1 (29 %), losses ..." (empty before the first step).
  std::string Line() const;
  // {"steps": N, "ms_per_step": {"total": .., "render": .., ...}}
  nlohmann::json ToJson() const;

 private:
  optim::StepTimes sum_;
  int steps_ = 0;
};

}  // namespace satsplat::jobs
