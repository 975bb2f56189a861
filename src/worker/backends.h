#pragma once
// Backends of the in-tree worker (`satsplat worker --backend NAME`, server.h), behind one interface and an
// explicit registry: BuiltinBackends() holds `identity` and `classical`; a layer above adds its own (the
// `oracle` of the synthetic scenes, which needs the scene and the renderer) with BackendRegistry::Add.
// Deterministic, no model, no network (docs/formats.md, "The worker protocol", "In-tree backends").

#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "io/raster.h"
#include "worker/protocol.h"

namespace satsplat::worker {

// Classical repair (ClassicalBackend): holes are filled by OpenCV's Navier-Stokes inpainting from this radius
// (not Telea's: OpenCV 4.6's Telea is wrong on float images, values far outside the surroundings)...
inline constexpr double kClassicalInpaintRadiusPx = 3.0;
// ...then an edge-aware bilateral filter removes the render's speckle: its window diameter,
inline constexpr int kClassicalBilateralDiameterPx = 5;
// its range sigma in [0, 1] colour units (edges of more contrast, such as shadow boundaries, stay sharp),
inline constexpr double kClassicalBilateralSigmaColor = 0.05;
// and its spatial sigma.
inline constexpr double kClassicalBilateralSigmaSpacePx = 1.5;
// Classical embedding: per-channel mean and standard deviation on a kClassicalEmbedGrid^2 grid of cells.
inline constexpr int kClassicalEmbedGrid = 4;

struct BackendOptions {
  std::string model_dir;  // `--model DIR`; empty: none
};

class Backend {
 public:
  virtual ~Backend() = default;
  virtual std::string name() const = 0;
  virtual std::vector<Op> capabilities() const = 0;
  // `input` is a protocol input (files.h: 3 or 4 bands); `request` carries the parameters and, in
  // request.line, the whole request line for backends that read fields of their own.
  // Returns 3 bands in [0, 1], any size (the server resamples to the requested size).
  virtual io::Image Refine(const io::Image& input, const Request& request);
  // Returns 1 band, finite, any size; what it holds is depth_kind().
  virtual io::Image Depth(const io::Image& input, const Request& request);
  virtual DepthKind depth_kind() const { return DepthKind::kDepth; }
  // Returns a non-empty finite feature vector.
  virtual std::vector<float> Embed(const io::Image& input, const Request& request);
};

using BackendFactory = std::function<std::unique_ptr<Backend>(const BackendOptions&)>;

class BackendRegistry {
 public:
  // Throws Error when `name` is taken.
  void Add(const std::string& name, const std::string& description, BackendFactory factory);
  // Throws Error listing the registered names when `name` is not one of them.
  std::unique_ptr<Backend> Make(const std::string& name, const BackendOptions& options) const;
  std::vector<std::string> names() const;
  // "identity: ...; classical: ..." for --help.
  std::string Describe() const;

 private:
  struct Entry {
    std::string name, description;
    BackendFactory factory;
  };
  std::vector<Entry> entries_;
};

// `identity` (refine returns the input's RGB, non-finite values as 0, clamped to [0, 1]: the self-distillation
// control) and `classical` (refine: holes inpainted, then the bilateral filter; embed: the colour-layout
// descriptor; no depth, see docs/formats.md).
BackendRegistry BuiltinBackends();

// The classical repair and descriptor, for tests and for other backends.
io::Image ClassicalRepair(const io::Image& input);
std::vector<float> ColourLayoutDescriptor(const io::Image& input);

// Resamples every band to width x height (area averaging when shrinking, bilinear when enlarging).
io::Image ResizeImage(const io::Image& image, int width, int height);

}  // namespace satsplat::worker
