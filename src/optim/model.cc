#include "optim/model.h"

namespace satsplat::optim {

template <typename T>
splat::Surfels<T> SelectSurfels(const splat::Surfels<T>& in, const std::vector<int>& rows) {
  splat::Surfels<T> out(static_cast<int>(rows.size()), in.channels());
  for (std::size_t k = 0; k < rows.size(); ++k) {
    const int r = rows[k], i = static_cast<int>(k);
    out.means_in_tile.row(i) = in.means_in_tile.row(r);
    out.quats.row(i) = in.quats.row(r);
    out.log_scales.row(i) = in.log_scales.row(r);
    out.opacity_logits(i) = in.opacity_logits(r);
    out.features.row(i) = in.features.row(r);
  }
  return out;
}

template <typename T>
void AppendSurfels(const splat::Surfels<T>& more, splat::Surfels<T>* out) {
  const int n = out->size(), m = more.size();
  splat::Surfels<T> all(n + m, out->channels() ? out->channels() : more.channels());
  all.means_in_tile << out->means_in_tile, more.means_in_tile;
  all.quats << out->quats, more.quats;
  all.log_scales << out->log_scales, more.log_scales;
  all.opacity_logits << out->opacity_logits, more.opacity_logits;
  all.features << out->features, more.features;
  *out = std::move(all);
}

template splat::Surfels<float> SelectSurfels(const splat::Surfels<float>&, const std::vector<int>&);
template splat::Surfels<double> SelectSurfels(const splat::Surfels<double>&, const std::vector<int>&);
template void AppendSurfels(const splat::Surfels<float>&, splat::Surfels<float>*);
template void AppendSurfels(const splat::Surfels<double>&, splat::Surfels<double>*);

}  // namespace satsplat::optim
