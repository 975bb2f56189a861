#include "util/rng.h"

#include <sstream>

#include "util/error.h"

namespace satsplat {

std::string Rng::State() const {
  std::ostringstream ss;
  ss << engine_;
  return ss.str();
}

void Rng::SetState(const std::string& state) {
  std::istringstream ss(state);
  std::mt19937_64 engine;
  ss >> engine;
  if (ss.fail()) Fail("invalid random generator state");
  engine_ = engine;
}

}  // namespace satsplat
