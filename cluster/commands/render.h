#pragma once
// `satsplat render` as a function, for the commands that render views themselves (`satsplat report`, `demo`).

#include <string>

#include "render/view_render.h"

namespace satsplat::cli {

// The command's options, as strings as the command line gives them (cluster/commands/render.cc documents them).
struct RenderArgs {
  std::string model, truth, out, view, target, sun, sun_time, image, size, gsd, radiometry = "mean", cameras;
  int orbit = 0, zoom_steps = 0, tile_px = render::kRenderTilePx;
  std::string elevation;
  std::string backend = "auto";  // compute.backend's values (src/compute/backend_choice.h)
};

// Checks every input, renders the views into a folder beside a.out and renames it to a.out (which must not
// exist or be empty), printing a line per view. Throws satsplat::Error / FileError on bad input.
void RunRender(const RenderArgs& a);

}  // namespace satsplat::cli
