#include "photogrammetry/triangulate.h"

#include <Eigen/Dense>
#include <cmath>

#include "geo/frame.h"
#include "util/error.h"
#include "util/options.h"

namespace satsplat::photogrammetry {

void TriangulationOptions::Check() const {
  SATSPLAT_CHECK_OPTION(std::isfinite(max_error_px) && max_error_px > 0, max_error_px, "must be finite and > 0");
  SATSPLAT_CHECK_OPTION_GE(max_iterations, 1);
  SATSPLAT_CHECK_OPTION(std::isfinite(tolerance_m) && tolerance_m > 0, tolerance_m, "must be finite and > 0");
  SATSPLAT_CHECK_OPTION_FINITE_GE(altitude_margin_m, 0.0);
}

const char* StatusName(TriangulationStatus s) {
  switch (s) {
    case TriangulationStatus::kOk:
      return "ok";
    case TriangulationStatus::kEpipolarError:
      return "epipolar error";
    case TriangulationStatus::kOutsideAltitude:
      return "outside the altitude bounds";
    case TriangulationStatus::kNotConverged:
      return "not converged";
  }
  return "?";
}

Triangulator::Triangulator(const Rectification& rect, const geo::TileFrame& frame, const geo::Box3& box,
                           const TriangulationOptions& options)
    : rect_(rect), frame_(frame), box_(box), options_(options) {
  options_.Check();
  rect.left_camera.Check();
  rect.right_camera.Check();
  A_.topRows<2>() = rect.left_camera.W;
  A_.bottomRows<2>() = rect.right_camera.W;
  b_ << rect.left_camera.b, rect.right_camera.b;
  const Eigen::Matrix3d AtA = A_.transpose() * A_;
  // Parallel cameras leave the depth along the common viewing direction free.
  const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(AtA, Eigen::EigenvaluesOnly);
  const Eigen::Vector3d ev = eig.eigenvalues();  // ascending
  if (!(ev(0) > 1e-12 * ev(2))) {
    Fail("{} and {}: the affine cameras are parallel, no triangulation", rect.left.name, rect.right.name);
  }
  pinv_ = AtA.inverse() * A_.transpose();
  // The tile frame -> geodetic Jacobian varies by parts per million over a tile: one at the box centre serves
  // the Gauss-Newton steps (it sets their direction, not the solution they converge to for exact matches).
  const Eigen::Vector3d c = 0.5 * (box.min + box.max);
  constexpr double kStepM = 1.0;
  for (int k = 0; k < 3; ++k) {
    const Eigen::Vector3d h = Eigen::Vector3d::Unit(k) * kStepM;
    dllh_dp_.col(k) = (frame.LonLatHFromTile(c + h) - frame.LonLatHFromTile(c - h)) / (2 * kStepM);
  }
}

Eigen::Vector3d Triangulator::Affine(const Eigen::Vector2d& left_px, const Eigen::Vector2d& right_px,
                                     double* residual_px) const {
  Eigen::Vector4d y;
  y << left_px, right_px;
  y -= b_;
  const Eigen::Vector3d p = pinv_ * y;
  if (residual_px) *residual_px = (A_ * p - y).norm();
  return p;
}

Eigen::Vector4d Triangulator::RpcResidual(const Eigen::Vector3d& p, const Eigen::Vector2d& left_px,
                                          const Eigen::Vector2d& right_px, Eigen::Vector3d* llh) const {
  *llh = frame_.LonLatHFromTile(p);
  Eigen::Vector4d r;
  r << rect_.left.rpc.Project(*llh) - left_px, rect_.right.rpc.Project(*llh) - right_px;
  return r;
}

TriangulatedPoint Triangulator::FromPixels(const Eigen::Vector2d& left_px, const Eigen::Vector2d& right_px) const {
  TriangulatedPoint out;
  out.p_tile = Affine(left_px, right_px, &out.error_px);
  if (options_.refine_with_rpc) {
    bool converged = false;
    Eigen::Vector3d llh;
    Eigen::Vector4d r = RpcResidual(out.p_tile, left_px, right_px, &llh);
    for (int it = 0; it < options_.max_iterations; ++it) {
      Eigen::Matrix<double, 4, 3> J;
      J.topRows<2>() = rect_.left.rpc.ProjectJacobian(llh) * dllh_dp_;
      J.bottomRows<2>() = rect_.right.rpc.ProjectJacobian(llh) * dllh_dp_;
      const Eigen::Vector3d step = -(J.transpose() * J).ldlt().solve(J.transpose() * r);
      out.p_tile += step;
      r = RpcResidual(out.p_tile, left_px, right_px, &llh);
      out.iterations = it + 1;
      if (!step.allFinite()) break;
      if (step.norm() < options_.tolerance_m) {
        converged = true;
        break;
      }
    }
    out.error_px = r.norm();
    if (!converged || !out.p_tile.allFinite()) {
      out.status = TriangulationStatus::kNotConverged;
      return out;
    }
  }
  if (!(out.error_px <= options_.max_error_px)) {
    out.status = TriangulationStatus::kEpipolarError;
  } else if (!(out.p_tile.z() >= box_.min.z() - options_.altitude_margin_m &&
               out.p_tile.z() <= box_.max.z() + options_.altitude_margin_m)) {
    out.status = TriangulationStatus::kOutsideAltitude;
  }
  return out;
}

TriangulatedPoint Triangulator::FromRectified(const Eigen::Vector2d& left_rectified, double disparity) const {
  return FromPixels(rect_.LeftFromRectified(left_rectified),
                    rect_.RightFromRectified(left_rectified + Eigen::Vector2d(disparity, 0)));
}

}  // namespace satsplat::photogrammetry
