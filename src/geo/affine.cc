#include "geo/affine.h"

#include <Eigen/Geometry>
#include <Eigen/QR>
#include <cmath>
#include <vector>

#include "geo/frame.h"
#include "geo/rpc.h"
#include "util/error.h"

namespace satsplat::geo {

AffineFit FitAffineCamera(const RpcModel& rpc, const TileFrame& frame, const Box3& box, int width, int height,
                          const AffineFitOptions& options) {
  SATSPLAT_CHECK(options.samples_xy >= 2 && options.samples_z >= 2, "affine fit needs >= 2 samples per axis");
  const int nxy = options.samples_xy, nz = options.samples_z;
  const int n = nxy * nxy * nz;
  Eigen::MatrixXd A(n, 4);
  Eigen::MatrixXd X(n, 2);
  int k = 0;
  for (int iz = 0; iz < nz; ++iz) {
    for (int iy = 0; iy < nxy; ++iy) {
      for (int ix = 0; ix < nxy; ++ix) {
        const Eigen::Vector3d t(double(ix) / (nxy - 1), double(iy) / (nxy - 1), double(iz) / (nz - 1));
        const Eigen::Vector3d p = box.min + t.cwiseProduct(box.max - box.min);
        A.row(k) << p.x(), p.y(), p.z(), 1.0;
        X.row(k) = rpc.Project(frame.LonLatHFromTile(p)).transpose();
        ++k;
      }
    }
  }
  // Centre the design matrix for conditioning (tile coordinates are hundreds of metres).
  const Eigen::RowVector4d mean = A.colwise().mean();
  Eigen::MatrixXd Ac = A;
  Ac.leftCols<3>().rowwise() -= mean.head<3>();
  const Eigen::MatrixXd F = Ac.colPivHouseholderQr().solve(X);  // 4 x 2
  AffineFit fit;
  fit.camera.W = F.topRows<3>().transpose();
  fit.camera.b = F.row(3).transpose() - fit.camera.W * mean.head<3>().transpose();
  fit.camera.width = width;
  fit.camera.height = height;
  double sum2 = 0;
  for (int i = 0; i < n; ++i) {
    const Eigen::Vector2d r = fit.camera.Project(A.row(i).head<3>().transpose()) - X.row(i).transpose();
    sum2 += r.squaredNorm();
    fit.max_px = std::max(fit.max_px, r.norm());
  }
  fit.rms_px = std::sqrt(sum2 / n);
  return fit;
}

}  // namespace satsplat::geo
