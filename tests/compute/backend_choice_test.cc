#include "compute/backend_choice.h"

#include <gtest/gtest.h>

#include <stdexcept>
#include <string>

#include "compute/parity_probe.h"
#include "compute/resident.h"
#include "test_main.h"
#include "util/error.h"

namespace satsplat::compute {
namespace {

TEST(BackendChoice, ParsesItsThreeValuesAndNamesThemOtherwise) {
  EXPECT_EQ(ParseBackendChoice("auto"), BackendChoice::kAuto);
  EXPECT_EQ(ParseBackendChoice("cpu"), BackendChoice::kCpu);
  EXPECT_EQ(ParseBackendChoice("cuda"), BackendChoice::kCuda);
  for (BackendChoice c : {BackendChoice::kAuto, BackendChoice::kCpu, BackendChoice::kCuda})
    EXPECT_EQ(ParseBackendChoice(ToString(c)), c);
  try {
    (void)ParseBackendChoice("gpu");
    ADD_FAILURE() << "'gpu' parsed";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("auto, cpu or cuda"), std::string::npos) << e.what();
    EXPECT_NE(std::string(e.what()).find("'gpu'"), std::string::npos) << e.what();
  }
}

// Until the CUDA backend is verified on a GPU, auto is the CPU on every machine, and says why.
TEST(BackendChoice, CpuIsTheCpuAndAutoSaysWhyItFellBack) {
  const SelectedBackend cpu = SelectBackend(BackendChoice::kCpu, -1);
  EXPECT_EQ(cpu.raster, &splat::CpuBackend());
  const SelectedBackend a = SelectBackend(BackendChoice::kAuto, -1);
  ASSERT_NE(a.raster, nullptr);
  if (!kCudaBackendVerified) {
    EXPECT_EQ(a.raster, &splat::CpuBackend());
    EXPECT_NE(a.description.find(CudaBackendBuilt() ? "not yet verified on a GPU" : "no CUDA backend"),
              std::string::npos)
        << a.description;
  } else if (a.raster->on_device()) {
    EXPECT_NE(a.description.find("parity probe passed"), std::string::npos) << a.description;
  } else {
    EXPECT_EQ(a.raster, &splat::CpuBackend());
    EXPECT_NE(a.description.find(CudaBackendBuilt() ? "no CUDA device" : "no CUDA backend"), std::string::npos)
        << a.description;
  }
}

TEST(BackendChoice, CudaWithoutADeviceIsAnErrorAtTheStart) {
  if (CudaBackendBuilt()) {
    try {
      const SelectedBackend c = SelectBackend(BackendChoice::kCuda, -1);
      GTEST_SKIP() << "a CUDA device is visible: " << c.description;
    } catch (const Error&) {
    }
  }
  try {
    (void)SelectBackend(BackendChoice::kCuda, -1);
    ADD_FAILURE() << "cuda without a device was accepted";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("compute.backend = cuda"), std::string::npos) << e.what();
  }
}

// A backend that is the CPU rasterizer with a fault: outputs or gradients off by `error` (relative), or a throw.
class FaultyBackend final : public splat::RasterBackend {
 public:
  enum class Fault { kNone, kOutputs, kGradients, kThrow };
  FaultyBackend(Fault fault, double error) : fault_(fault), error_(error) {}
  std::string name() const override { return "faulty"; }
  bool on_device() const override { return true; }
  splat::RenderOutputs<float> Render(const splat::Surfels<float>& s, const splat::AffineCamera& cam,
                                     const splat::RenderOptions& o, splat::RenderState<float>* st) const override {
    if (fault_ == Fault::kThrow) throw std::runtime_error("device lost");
    splat::RenderOutputs<float> out = splat::RenderCpu(s, cam, o, st);
    if (fault_ == Fault::kOutputs) out.alpha.data[out.alpha.data.size() / 2] += float(error_);
    return out;
  }
  void BackwardAdd(const splat::Surfels<float>& s, const splat::AffineCamera& cam, const splat::RenderOptions& o,
                   const splat::RenderState<float>& st, const splat::OutputGrads<float>& og,
                   splat::Surfels<float>* g, Eigen::Vector2d* gb, splat::DensifyStats* stats) const override {
    splat::RenderBackwardAddCpu(s, cam, o, st, og, g, gb, stats);
    if (fault_ == Fault::kGradients) g->means_in_tile *= float(1 + error_);
  }

 private:
  Fault fault_;
  double error_;
};

// The probe passes the CPU itself exactly, and fails a backend whose outputs or gradients are off by more than
// its tolerances, or that throws, naming what disagreed.
TEST(ParityProbe, PassesTheCpuAndFailsAFaultyBackend) {
  const ProbeResult cpu = ProbeParity(splat::CpuBackend());
  EXPECT_TRUE(cpu.passed) << cpu.failure;
  EXPECT_EQ(cpu.output_error, 0.0);
  EXPECT_EQ(cpu.grad_error, 0.0);
  using F = FaultyBackend::Fault;
  EXPECT_TRUE(ProbeParity(FaultyBackend(F::kNone, 0)).passed);
  const ProbeResult tiny = ProbeParity(FaultyBackend(F::kGradients, 0.1 * kProbeGradTolerance));
  EXPECT_TRUE(tiny.passed) << tiny.failure;
  const ProbeResult out = ProbeParity(FaultyBackend(F::kOutputs, 0.01));
  EXPECT_FALSE(out.passed);
  EXPECT_NE(out.failure.find("outputs differ"), std::string::npos) << out.failure;
  const ProbeResult grad = ProbeParity(FaultyBackend(F::kGradients, 10 * kProbeGradTolerance));
  EXPECT_FALSE(grad.passed);
  EXPECT_NE(grad.failure.find("gradients differ"), std::string::npos) << grad.failure;
  const ProbeResult thrown = ProbeParity(FaultyBackend(F::kThrow, 0));
  EXPECT_FALSE(thrown.passed);
  EXPECT_NE(thrown.failure.find("device lost"), std::string::npos) << thrown.failure;
}

// The training step is resident only on a device backend: none for the CPU (or no backend); a device backend
// that is no CUDA device's (device() -1) cannot be made resident, and says so.
TEST(ResidentStepFor, TheCpuKeepsTheStepAndAnUnknownDeviceIsAnError) {
  const optim::OptimiseOptions o;
  EXPECT_EQ(ResidentStepFor(nullptr, o, 1.0), nullptr);
  EXPECT_EQ(ResidentStepFor(&splat::CpuBackend(), o, 1.0), nullptr);
  const FaultyBackend device(FaultyBackend::Fault::kNone, 0);
  try {
    ResidentStepFor(&device, o, 1.0);
    ADD_FAILURE() << "a device backend without a CUDA device was made resident";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("faulty"), std::string::npos) << e.what();
  }
}

}  // namespace
}  // namespace satsplat::compute
