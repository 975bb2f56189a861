#include "optim/adam.h"

namespace satsplat::optim {

void AdamGroup::Select(const std::vector<int>& rows, int width) {
  if (m.empty()) return;
  std::vector<double> nm, nv;
  nm.reserve(rows.size() * std::size_t(width));
  nv.reserve(rows.size() * std::size_t(width));
  for (int r : rows) {
    for (int k = 0; k < width; ++k) {
      nm.push_back(m[std::size_t(r) * width + k]);
      nv.push_back(v[std::size_t(r) * width + k]);
    }
  }
  m = std::move(nm);
  v = std::move(nv);
}

void AdamGroup::AppendZeros(int count, int width) {
  if (m.empty()) return;
  m.resize(m.size() + std::size_t(count) * width, 0.0);
  v.resize(v.size() + std::size_t(count) * width, 0.0);
}

}  // namespace satsplat::optim
