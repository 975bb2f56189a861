#include "optim/geometry_terms.h"

#include <Eigen/LU>
#include <algorithm>

#include "optim/model.h"
#include "util/error.h"

namespace satsplat::optim {
namespace {

// Floor of d_z^2 (the squared vertical component of the view direction) in the distortion's conversion to
// depth along the ray. Ours: 1e-6, far below any camera the optimisation sees (elevations of 5 deg and more).
inline constexpr double kMinViewDirectionZ2 = 1e-6;

// img += add (img allocated like `add` where it is empty); nothing for an empty `add`.
template <typename T>
void AddImage(Image<T>* img, const Image<T>& add) {
  if (add.empty()) return;
  if (img->empty()) {
    *img = add;
    return;
  }
  for (std::size_t k = 0; k < add.data.size(); ++k) img->data[k] += add.data[k];
}

}  // namespace

splat::RenderOptions GeometryRenderOptions() {
  splat::RenderOptions ro;
  ro.features = false;
  ro.depth = ro.alpha = ro.normal = ro.distortion = true;
  ro.depth_measure = splat::DepthMeasure::kAltitude;
  return ro;
}

template <typename T>
double GeometryTermsOnOutputs(const splat::RenderOutputs<T>& out, const splat::AffineCamera& cam,
                              const OptimiseOptions& opt, double depth_unit_m, const GeometryWeights& weights,
                              const NonDeduced<Image<T>>* mono_depth, const NonDeduced<Image<T>>* mask,
                              splat::OutputGrads<T>* output_grads, GeometryLosses* losses) {
  GeometryLosses values;
  const double w_norm = weights.norm, w_dist = weights.dist, w_depth = weights.depth;
  if (!AnyGeometryTerm(weights)) {
    if (losses) *losses = values;
    return 0;
  }
  SATSPLAT_CHECK(!out.depth.empty() && !out.alpha.empty() && !out.normal.empty() && !out.distortion.empty(),
                 "optim::GeometryTermsOnOutputs: the render lacks depth, alpha, normal or distortion");
  splat::OutputGrads<T> og;
  og.depth = splat::Image<T>(1, cam.height, cam.width);
  og.alpha = splat::Image<T>(1, cam.height, cam.width);
  og.normal = splat::Image<T>(3, cam.height, cam.width);
  og.distortion = splat::Image<T>(1, cam.height, cam.width);
  // The altitude map the normal and depth terms read: the surface's (blend / alpha) or the raw blend.
  const Image<T> altitude = opt.normalise_altitude ? SurfaceAltitude(out.depth, out.alpha) : out.depth;
  Image<T> g_altitude(1, cam.height, cam.width);
  double total = 0;
  if (w_norm > 0) {
    Image<T> gn, ga, gd;
    const double l = NormalConsistencyLoss<T>(out.normal, out.alpha, altitude, cam, mask, &gn, &ga, &gd);
    values.norm = l;
    total += w_norm * l;
    for (std::size_t k = 0; k < gn.data.size(); ++k) og.normal.data[k] += T(w_norm * gn.data[k]);
    for (std::size_t k = 0; k < ga.data.size(); ++k) og.alpha.data[k] += T(w_norm * ga.data[k]);
    for (std::size_t k = 0; k < gd.data.size(); ++k) g_altitude.data[k] += T(w_norm * gd.data[k]);
  }
  if (w_dist > 0) {
    // The rasterizer's distortion is on altitude; along one ray altitude = const + t d_z, so dividing by d_z^2
    // gives the distortion along the ray (view depth t), as 2DGS defines it.
    const double dz = cam.ViewDirection().z();
    double scale = 1.0 / std::max(kMinViewDirectionZ2, dz * dz);
    if (opt.distortion_ndc) scale /= depth_unit_m * depth_unit_m;
    Image<T> gdist;
    const double l = scale * DistortionLoss<T>(out.distortion, mask, &gdist);
    values.dist = l;
    total += w_dist * l;
    for (std::size_t k = 0; k < gdist.data.size(); ++k) og.distortion.data[k] += T(w_dist * scale * gdist.data[k]);
  }
  if (mono_depth && w_depth > 0 && !mono_depth->empty()) {
    // View depth from the altitude map: p = [W; e_z]^-1 [x - b; A], t = d . p = c . (x - b) + c_A A.
    Eigen::Matrix3d M;
    M << cam.W, Eigen::RowVector3d(0, 0, 1);
    const Eigen::RowVector3d c = cam.ViewDirection().transpose() * M.inverse();
    Image<T> t(1, cam.height, cam.width), gt;
    for (int r = 0; r < cam.height; ++r)
      for (int col = 0; col < cam.width; ++col) {
        t.at(0, r, col) = T(c[0] * (col - cam.b.x()) + c[1] * (r - cam.b.y()) + c[2] * altitude.at(0, r, col));
      }
    const double l = PearsonDepthLoss<T>(t, *mono_depth, mask, &gt);
    values.depth = l;
    total += w_depth * l;
    for (std::size_t k = 0; k < gt.data.size(); ++k) g_altitude.data[k] += T(w_depth * c[2] * gt.data[k]);
  }
  // Chain the altitude map's gradient to the raw blend and alpha.
  if (opt.normalise_altitude) {
    SurfaceAltitudeBackward(altitude, out.alpha, g_altitude, &og.depth, &og.alpha);
  } else {
    for (std::size_t k = 0; k < g_altitude.data.size(); ++k) og.depth.data[k] += g_altitude.data[k];
  }
  AddImage(&output_grads->depth, og.depth);
  AddImage(&output_grads->alpha, og.alpha);
  AddImage(&output_grads->normal, og.normal);
  AddImage(&output_grads->distortion, og.distortion);
  if (losses) *losses = values;
  return total;
}

template <typename T>
double GeometryTerms(const splat::Surfels<T>& surfels, const splat::AffineCamera& cam, const OptimiseOptions& opt,
                     double depth_unit_m, const GeometryWeights& weights, const NonDeduced<Image<T>>* mono_depth,
                     const NonDeduced<Image<T>>* mask, NonDeduced<splat::Surfels<T>>* grad_surfels,
                     Eigen::Vector2d* grad_offset, GeometryLosses* losses) {
  if (!AnyGeometryTerm(weights)) {
    if (losses) *losses = GeometryLosses{};
    return 0;
  }
  splat::RenderOptions ro = GeometryRenderOptions();
  ro.backend = opt.backend;
  splat::RenderState<T> state;
  const auto out = splat::Render<T>(surfels, cam, ro, &state);
  splat::OutputGrads<T> og;
  const double total =
      GeometryTermsOnOutputs<T>(out, cam, opt, depth_unit_m, weights, mono_depth, mask, &og, losses);
  Eigen::Vector2d g_b = Eigen::Vector2d::Zero();
  splat::RenderBackwardAdd<T>(surfels, cam, ro, state, og, grad_surfels, &g_b, nullptr);
  if (grad_offset) *grad_offset += g_b;
  return total;
}

template double GeometryTermsOnOutputs<float>(const splat::RenderOutputs<float>&, const splat::AffineCamera&,
                                              const OptimiseOptions&, double, const GeometryWeights&,
                                              const Image<float>*, const Image<float>*, splat::OutputGrads<float>*,
                                              GeometryLosses*);
template double GeometryTermsOnOutputs<double>(const splat::RenderOutputs<double>&, const splat::AffineCamera&,
                                               const OptimiseOptions&, double, const GeometryWeights&,
                                               const Image<double>*, const Image<double>*,
                                               splat::OutputGrads<double>*, GeometryLosses*);
template double GeometryTerms<float>(const splat::Surfels<float>&, const splat::AffineCamera&,
                                     const OptimiseOptions&, double, const GeometryWeights&, const Image<float>*,
                                     const Image<float>*, splat::Surfels<float>*, Eigen::Vector2d*,
                                     GeometryLosses*);
template double GeometryTerms<double>(const splat::Surfels<double>&, const splat::AffineCamera&,
                                      const OptimiseOptions&, double, const GeometryWeights&, const Image<double>*,
                                      const Image<double>*, splat::Surfels<double>*, Eigen::Vector2d*,
                                      GeometryLosses*);

std::vector<char> ReachedSurfels(const splat::Surfels<float>& grad) {
  std::vector<char> reached(std::size_t(grad.size()), 0);
  for (int i = 0; i < grad.size(); ++i) {
    reached[std::size_t(i)] = !grad.means_in_tile.row(i).isZero(0) || !grad.quats.row(i).isZero(0) ||
                              !grad.log_scales.row(i).isZero(0) || grad.opacity_logits(i) != 0.0f ||
                              !grad.features.row(i).isZero(0);
  }
  return reached;
}

double AddReachedOpacityEntropy(double weight, const Eigen::VectorXf& logits, const std::vector<char>& reached,
                                Eigen::VectorXf* grad_logits) {
  Eigen::VectorXf go;
  const double l = OpacityEntropyLoss<float>(logits, &go);
  for (Eigen::Index i = 0; i < logits.size(); ++i) {
    if (reached[std::size_t(i)]) (*grad_logits)(i) += float(weight) * go(i);
  }
  return l;
}

}  // namespace satsplat::optim
