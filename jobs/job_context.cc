#include "jobs/job_context.h"

#include <spdlog/spdlog.h>

#include "compute/resident.h"
#include "util/error.h"

namespace satsplat::jobs {

const ModelRecord& JobContext::LatestModel() const {
  if (models.empty()) Fail("no stage before this one wrote a model (job.stages must start with a model stage)");
  return models.back();
}

const ModelRecord& JobContext::FirstModel() const {
  if (models.empty()) Fail("no stage before this one wrote a model (job.stages must start with a model stage)");
  return models.front();
}

io::StoredModel JobContext::ToStored(const optim::SceneModel& m) const {
  SATSPLAT_CHECK(frame.has_value(), "the views stage sets the frame before a model is stored");
  io::StoredModel s;
  s.utm_epsg = frame->zone().Epsg();
  s.origin_utm_h = frame->origin();
  s.surfels = m.surfels;
  for (const auto& v : views) s.image_names.push_back(v.name);
  s.radiometry = m.radiometry;
  s.camera_offsets_px = m.camera_offsets_px;
  s.attributes["config"] = options.config.ToToml();
  return s;
}

optim::SceneModel FromStored(const io::StoredModel& s) {
  optim::SceneModel m;
  m.surfels = s.surfels;
  m.radiometry = s.radiometry;
  m.camera_offsets_px = s.camera_offsets_px;
  return m;
}

void JobContext::MakeResident(optim::Trainer* trainer, const optim::OptimiseOptions& optimise,
                              const char* stage) const {
  std::unique_ptr<optim::ResidentStep> resident =
      compute::ResidentStepFor(optimise.backend, optimise, trainer->depth_unit_m());
  if (resident == nullptr) return;
  spdlog::info(
      "{}: the training step resident on {} (surfels, gradients, moments, losses and densification on "
      "the device)",
      stage, resident->name());
  trainer->SetResidentStep(std::move(resident));
}

}  // namespace satsplat::jobs
