#include "jobs/checkpoint.h"

#include <fmt/format.h>

#include <Eigen/Core>
#include <map>
#include <string>
#include <vector>

#include "io/model_store.h"
#include "util/error.h"

namespace satsplat::jobs {
namespace fs = std::filesystem;
namespace {

io::NamedArray Flat(const double* p, std::size_t n, std::vector<std::int64_t> dims) {
  return {std::move(dims), std::vector<double>(p, p + n)};
}
template <typename M>
io::NamedArray FlatOf(const M& m) {
  const Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> d = m.template cast<double>();
  return Flat(d.data(), std::size_t(d.size()), {d.rows(), d.cols()});
}

}  // namespace

void WriteCheckpoint(const fs::path& path, const optim::TrainerState& s) {
  std::map<std::string, io::NamedArray> a;
  const auto& sf = s.model.surfels;
  a["surfels/means"] = FlatOf(sf.means_in_tile);
  a["surfels/quats"] = FlatOf(sf.quats);
  a["surfels/log_scales"] = FlatOf(sf.log_scales);
  a["surfels/opacity_logits"] = FlatOf(sf.opacity_logits);
  a["surfels/features"] = FlatOf(sf.features);
  const std::int64_t n = std::int64_t(s.model.radiometry.size());
  io::NamedArray gain{{n, 3, 3}, {}}, bias{{n, 3}, {}}, amb{{n, 3}, {}}, off{{n, 2}, {}};
  for (std::size_t i = 0; i < s.model.radiometry.size(); ++i) {
    const auto& r = s.model.radiometry[i];
    for (int u = 0; u < 3; ++u)
      for (int v = 0; v < 3; ++v) gain.values.push_back(r.gain(u, v));
    for (int u = 0; u < 3; ++u) bias.values.push_back(r.bias[u]), amb.values.push_back(r.ambient[u]);
    off.values.push_back(s.model.camera_offsets_px[i].x());
    off.values.push_back(s.model.camera_offsets_px[i].y());
  }
  a["radiometry/gain"] = gain;
  a["radiometry/bias"] = bias;
  a["radiometry/ambient"] = amb;
  a["camera_offsets_px"] = off;
  std::map<std::string, std::string> attrs;
  std::string names;
  for (const auto& [name, g] : s.groups) {
    a["adam/" + name + "/m"] = io::NamedArray{{std::int64_t(g.m.size())}, g.m};
    a["adam/" + name + "/v"] = io::NamedArray{{std::int64_t(g.v.size())}, g.v};
    attrs["adam/" + name + "/step"] = std::to_string(g.step);
    attrs["adam/" + name + "/lr"] = fmt::format("{:.17g}", g.learning_rate);
    names += (names.empty() ? "" : ",") + name;
  }
  a["order"] = io::NamedArray{{std::int64_t(s.order.size())}, std::vector<double>(s.order.begin(), s.order.end())};
  attrs["adam_groups"] = names;
  attrs["iteration"] = std::to_string(s.iteration);
  attrs["rng_state"] = s.rng_state;
  attrs["order_pos"] = std::to_string(s.order_pos);
  attrs["initial_surfels"] = std::to_string(s.initial_surfels);
  io::WriteArraysHdf5(path, a, attrs);
}

optim::TrainerState ReadCheckpoint(const fs::path& path) {
  std::map<std::string, io::NamedArray> a;
  std::map<std::string, std::string> attrs;
  io::ReadArraysHdf5(path, &a, &attrs);
  auto need = [&](const std::string& k) -> const io::NamedArray& {
    const auto it = a.find(k);
    if (it == a.end()) FailFile(path.string(), "checkpoint has no array '{}'", k);
    return it->second;
  };
  auto attr = [&](const std::string& k) -> const std::string& {
    const auto it = attrs.find(k);
    if (it == attrs.end()) FailFile(path.string(), "checkpoint has no attribute '{}'", k);
    return it->second;
  };
  optim::TrainerState s;
  const auto& means = need("surfels/means");
  const int n = int(means.dims.at(0));
  const int c = int(need("surfels/features").dims.at(1));
  s.model.surfels.Resize(n, c);
  auto fill = [&](auto& m, const io::NamedArray& arr) {
    if (std::int64_t(arr.values.size()) != std::int64_t(m.size()))
      FailFile(path.string(), "inconsistent checkpoint");
    Eigen::Index k = 0;
    for (Eigen::Index r = 0; r < m.rows(); ++r)
      for (Eigen::Index q = 0; q < m.cols(); ++q) m(r, q) = float(arr.values[std::size_t(k++)]);
  };
  fill(s.model.surfels.means_in_tile, means);
  fill(s.model.surfels.quats, need("surfels/quats"));
  fill(s.model.surfels.log_scales, need("surfels/log_scales"));
  fill(s.model.surfels.opacity_logits, need("surfels/opacity_logits"));
  fill(s.model.surfels.features, need("surfels/features"));
  const auto& gain = need("radiometry/gain");
  const auto& bias = need("radiometry/bias");
  const auto& amb = need("radiometry/ambient");
  const auto& off = need("camera_offsets_px");
  const std::size_t images = std::size_t(gain.dims.at(0));
  s.model.radiometry.resize(images);
  s.model.camera_offsets_px.resize(images);
  for (std::size_t i = 0; i < images; ++i) {
    for (int u = 0; u < 3; ++u)
      for (int v = 0; v < 3; ++v) s.model.radiometry[i].gain(u, v) = gain.values[i * 9 + std::size_t(u * 3 + v)];
    for (int u = 0; u < 3; ++u) {
      s.model.radiometry[i].bias[u] = bias.values[i * 3 + std::size_t(u)];
      s.model.radiometry[i].ambient[u] = amb.values[i * 3 + std::size_t(u)];
    }
    s.model.camera_offsets_px[i] = Eigen::Vector2d(off.values[i * 2], off.values[i * 2 + 1]);
  }
  std::string names = attr("adam_groups");
  std::size_t pos = 0;
  while (!names.empty() && pos <= names.size()) {
    const std::size_t comma = names.find(',', pos);
    const std::string name = names.substr(pos, comma == std::string::npos ? std::string::npos : comma - pos);
    optim::AdamGroup g;
    g.m = need("adam/" + name + "/m").values;
    g.v = need("adam/" + name + "/v").values;
    g.step = std::stol(attr("adam/" + name + "/step"));
    g.learning_rate = std::stod(attr("adam/" + name + "/lr"));
    s.groups.emplace_back(name, std::move(g));
    if (comma == std::string::npos) break;
    pos = comma + 1;
  }
  for (double v : need("order").values) s.order.push_back(int(v));
  s.iteration = std::stoi(attr("iteration"));
  s.rng_state = attr("rng_state");
  s.order_pos = std::stoi(attr("order_pos"));
  s.initial_surfels = std::stoi(attr("initial_surfels"));
  return s;
}

}  // namespace satsplat::jobs
