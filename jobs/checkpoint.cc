#include "jobs/checkpoint.h"

#include <fmt/format.h>

#include <charconv>
#include <map>
#include <string>
#include <system_error>
#include <vector>

#include "io/model_arrays.h"
#include "io/model_store.h"
#include "util/error.h"

namespace satsplat::jobs {
namespace fs = std::filesystem;
namespace {

// The checkpoint's own arrays and attributes (docs/formats.md, "Checkpoint"). The model's arrays carry the
// model's dataset names (io/model_arrays.h), written and read by the model's flattener.
//
// Per optimiser group <g>: arrays adam/<g>/m and adam/<g>/v (the moments), attributes adam/<g>/step and
// adam/<g>/lr.
constexpr const char* kAdamPrefix = "adam/";
constexpr const char* kMomentMSuffix = "/m";
constexpr const char* kMomentVSuffix = "/v";
constexpr const char* kStepSuffix = "/step";
constexpr const char* kLearningRateSuffix = "/lr";
// The optimiser groups' names in the trainer's order, separated by kGroupSeparator.
constexpr const char* kAdamGroupsAttribute = "adam_groups";
constexpr char kGroupSeparator = ',';
// The current epoch's view order (float64, exact for any int) and the position in it.
constexpr const char* kOrderArray = "order";
constexpr const char* kOrderPosAttribute = "order_pos";
constexpr const char* kIterationAttribute = "iteration";
constexpr const char* kRngStateAttribute = "rng_state";
constexpr const char* kInitialSurfelsAttribute = "initial_surfels";
// The centres' array in checkpoints written before the checkpoint took the model's dataset names
// (docs/formats.md, "Checkpoint"): such a file is refused with a message that says so.
constexpr const char* kOldMeansArray = "surfels/means";

// The value of attribute `key`, all of `text`; FileError naming `file` otherwise.
template <typename T>
T ParseNumber(const std::string& file, const std::string& key, const std::string& text) {
  T value{};
  const char* end = text.data() + text.size();
  const auto [ptr, ec] = std::from_chars(text.data(), end, value);
  if (ec != std::errc() || ptr != end || text.empty()) {
    FailFile(file, "checkpoint attribute '{}' is not a number: '{}'", key, text);
  }
  return value;
}

}  // namespace

void WriteCheckpoint(const fs::path& path, const optim::TrainerState& s) {
  std::map<std::string, io::NamedArray> a = io::FlattenSurfels<double>(s.model.surfels);
  a.merge(io::FlattenImageParameters(s.model.radiometry, s.model.camera_offsets_px));
  std::map<std::string, std::string> attrs;
  std::string names;
  for (const auto& [name, g] : s.groups) {
    const std::string prefix = kAdamPrefix + name;
    a[prefix + kMomentMSuffix] = io::NamedArray{{std::int64_t(g.m.size())}, g.m};
    a[prefix + kMomentVSuffix] = io::NamedArray{{std::int64_t(g.v.size())}, g.v};
    attrs[prefix + kStepSuffix] = std::to_string(g.step);
    attrs[prefix + kLearningRateSuffix] = fmt::format("{:.17g}", g.learning_rate);
    if (!names.empty()) names += kGroupSeparator;
    names += name;
  }
  a[kOrderArray] =
      io::NamedArray{{std::int64_t(s.order.size())}, std::vector<double>(s.order.begin(), s.order.end())};
  attrs[kAdamGroupsAttribute] = names;
  attrs[kIterationAttribute] = std::to_string(s.iteration);
  attrs[kRngStateAttribute] = s.rng_state;
  attrs[kOrderPosAttribute] = std::to_string(s.order_pos);
  attrs[kInitialSurfelsAttribute] = std::to_string(s.initial_surfels);
  io::WriteArraysHdf5(path, a, attrs);
}

optim::TrainerState ReadCheckpoint(const fs::path& path) {
  const std::string file = path.string();
  std::map<std::string, io::NamedArray> a;
  std::map<std::string, std::string> attrs;
  io::ReadArraysHdf5(path, &a, &attrs);
  auto need = [&](const std::string& k) -> const io::NamedArray& {
    const auto it = a.find(k);
    if (it == a.end()) FailFile(file, "checkpoint has no array '{}'", k);
    return it->second;
  };
  auto attr = [&](const std::string& k) -> const std::string& {
    const auto it = attrs.find(k);
    if (it == attrs.end()) FailFile(file, "checkpoint has no attribute '{}'", k);
    return it->second;
  };
  if (a.count(kOldMeansArray) != 0 && a.count(io::kMeansDataset) == 0) {
    FailFile(file,
             "checkpoint has the array names of an older satsplat ('{}', not '{}'); delete it to restart the "
             "stage from its start",
             kOldMeansArray, io::kMeansDataset);
  }
  for (const char* k : io::kSurfelDatasets) need(k);
  for (const char* k : io::kImageParameterDatasets) need(k);

  optim::TrainerState s;
  s.model.surfels = io::UnflattenSurfels(a, file);
  io::UnflattenImageParameters(a, file, &s.model.radiometry, &s.model.camera_offsets_px);

  const std::string& names = attr(kAdamGroupsAttribute);
  std::size_t pos = 0;
  while (!names.empty() && pos <= names.size()) {
    const std::size_t sep = names.find(kGroupSeparator, pos);
    const std::string name = names.substr(pos, sep == std::string::npos ? std::string::npos : sep - pos);
    const std::string prefix = kAdamPrefix + name;
    optim::AdamGroup g;
    g.m = need(prefix + kMomentMSuffix).values;
    g.v = need(prefix + kMomentVSuffix).values;
    g.step = ParseNumber<long>(file, prefix + kStepSuffix, attr(prefix + kStepSuffix));
    g.learning_rate = ParseNumber<double>(file, prefix + kLearningRateSuffix, attr(prefix + kLearningRateSuffix));
    s.groups.emplace_back(name, std::move(g));
    if (sep == std::string::npos) break;
    pos = sep + 1;
  }
  for (const double v : need(kOrderArray).values) s.order.push_back(int(v));
  s.iteration = ParseNumber<int>(file, kIterationAttribute, attr(kIterationAttribute));
  s.rng_state = attr(kRngStateAttribute);
  s.order_pos = ParseNumber<int>(file, kOrderPosAttribute, attr(kOrderPosAttribute));
  s.initial_surfels = ParseNumber<int>(file, kInitialSurfelsAttribute, attr(kInitialSurfelsAttribute));
  return s;
}

}  // namespace satsplat::jobs
