// satsplat synth --preset tiny|small|jax-like --seed N --out DIR [--rpc-bias-px B]

#include "synth/synth.h"

#include <spdlog/spdlog.h>

#include <CLI/CLI.hpp>
#include <iostream>
#include <memory>

#include "commands/commands.h"

namespace satsplat::cli {

void RegisterSynthCommand(CLI::App& app) {
  CLI::App* cmd = app.add_subcommand("synth", "Synthesise a DFC2019-like scene with exact ground truth");
  auto opt = std::make_shared<synth::SynthOptions>();
  auto out = std::make_shared<std::string>();
  cmd->add_option("--preset", opt->preset, "tiny (tests), small (demo) or jax-like (a DFC2019 tile)")
      ->check(CLI::IsMember({"tiny", "small", "jax-like"}))
      ->default_val("tiny");
  cmd->add_option("--seed", opt->seed, "Random seed; the same seed gives byte-identical files")->default_val(1);
  cmd->add_option("--out", *out, "Output folder (must not exist, or be empty)")->required();
  cmd->add_flag("!--no-mono-depth", opt->mono_depth,
                "Do not write depth/<image>.tif (the simulated monocular depth)");
  cmd->add_option("--rpc-bias-px", opt->rpc_bias_px, "Offset each RPC by this many pixels (for bundle adjustment)")
      ->default_val(0.0)
      ->check(CLI::Range(0.0, 50.0));
  cmd->callback([opt, out] {
    opt->out = *out;
    const synth::SynthSummary s = synth::Synthesize(*opt);
    double worst = 0;
    for (const auto& im : s.images) worst = std::max(worst, im.rpc_max_px);
    std::cout << fmt::format("synth: {} images of {} in {} ({:.1f} s); RPC fit residual max {:.2e} px\n",
                             s.images.size(), s.aoi, s.out.string(), s.seconds, worst);
  });
}

}  // namespace satsplat::cli
