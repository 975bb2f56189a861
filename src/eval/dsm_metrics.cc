#include "eval/dsm_metrics.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "util/error.h"

namespace satsplat::eval {
namespace {

constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

// Shifts whose overlap is under half of the best overlap in the search window are not considered: a mean over
// a small remainder of the box could win by having dropped the hard pixels rather than by fitting them.
constexpr double kMinOverlapFraction = 0.5;
// dsmr's NCC denominator guard, sigma_u * sigma_v + 1e-8.
constexpr double kDsmrNccEpsilon = 1e-8;
// Coarse integer search: the best 4 shifts on the subsampled pixels are re-evaluated on all pixels with their
// 3x3 neighbourhoods, which absorbs the subsampling noise of the objective (a few mm on 64k+ pixels).
constexpr int kCoarseCandidates = 4;
// The compass search starts at half a pixel (the integer optimum is within half a pixel of the true one when
// the objective is unimodal there) and may wander up to one pixel from it.
constexpr double kSubpixelInitialStepPx = 0.5;
constexpr double kSubpixelMaxDeviationPx = 1.0;

// Median of v (reorders it); v is not empty. The midpoint of the two middle values for an even count, which is
// one of the L1 minimisers.
double Median(std::vector<float>& v) {
  const std::size_t mid = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid), v.end());
  const double hi = v[mid];
  if (v.size() % 2 == 1) return hi;
  const double lo = *std::max_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(mid));
  return 0.5 * (lo + hi);
}

double MeanClippedAbs(const std::vector<float>& d, double dz, double clip) {
  double sum = 0;
  for (const float x : d) sum += std::min(std::abs(double(x) + dz), clip);
  return sum / double(d.size());
}

// Bilinear reading of the prediction at (row + margin + v, col + margin + u) for all ground-truth pixels.
// Neighbours with zero weight are not read, so integer shifts return the stored values exactly; a pixel any of
// whose weighted neighbours is NaN (or outside the extended grid) has no prediction.
class ShiftedPrediction {
 public:
  ShiftedPrediction(const DsmPair& pair, const PixelShift& shift) : pair_(pair) {
    const double fu = std::floor(shift.u), fv = std::floor(shift.v);
    iu_ = static_cast<int>(fu);
    iv_ = static_cast<int>(fv);
    const double au = shift.u - fu, av = shift.v - fv;
    w_ = {(1 - au) * (1 - av), au * (1 - av), (1 - au) * av, au * av};
    // Rows (cols) whose 2x2 neighbourhood lies inside the extended grid.
    const int m = pair.margin_px;
    row0_ = std::max(0, -(m + iv_));
    row1_ = std::min(pair.height, pair.pred_height() - 1 - m - iv_);
    col0_ = std::max(0, -(m + iu_));
    col1_ = std::min(pair.width, pair.pred_width() - 1 - m - iu_);
    // A zero-weight neighbour may be outside the grid: allow the last row / col then.
    if (av == 0) row1_ = std::min(pair.height, pair.pred_height() - m - iv_);
    if (au == 0) col1_ = std::min(pair.width, pair.pred_width() - m - iu_);
  }

  bool RowInside(int row) const { return row >= row0_ && row < row1_; }
  bool ColInside(int col) const { return col >= col0_ && col < col1_; }

  // NaN when there is no prediction.
  float At(int row, int col) const {
    if (!RowInside(row) || !ColInside(col)) return kNaN;
    const int pw = pair_.pred_width();
    const std::size_t base = static_cast<std::size_t>(row + pair_.margin_px + iv_) * pw +
                             static_cast<std::size_t>(col + pair_.margin_px + iu_);
    const std::size_t idx[4] = {base, base + 1, base + pw, base + pw + 1};
    double sum = 0;
    for (int k = 0; k < 4; ++k) {
      if (w_[k] == 0) continue;
      const float p = pair_.pred[idx[k]];
      if (!std::isfinite(p)) return kNaN;
      sum += w_[k] * p;
    }
    return static_cast<float>(sum);
  }

 private:
  const DsmPair& pair_;
  int iu_ = 0, iv_ = 0;
  std::array<double, 4> w_{};
  int row0_ = 0, row1_ = 0, col0_ = 0, col1_ = 0;
};

// Differences pred(shift) - gt over the mask where both exist.
// `stride` > 1 reads every stride-th row and column only (the coarse stage of the integer search).
void GatherDifferences(const DsmPair& pair, const std::vector<std::uint8_t>& mask, const PixelShift& shift,
                       int stride, std::vector<float>& out) {
  out.clear();
  const ShiftedPrediction pred(pair, shift);
  for (int r = 0; r < pair.height; r += stride) {
    if (!pred.RowInside(r)) continue;
    const std::size_t row = static_cast<std::size_t>(r) * pair.width;
    for (int c = 0; c < pair.width; c += stride) {
      if (!mask[row + c]) continue;
      const float p = pred.At(r, c);
      if (std::isfinite(p)) out.push_back(p - pair.gt[row + c]);
    }
  }
}

struct Candidate {
  PixelShift shift;
  double dz = 0;
  double objective = std::numeric_limits<double>::infinity();
  std::int64_t pixels = 0;
};

Candidate Evaluate(const DsmPair& pair, const std::vector<std::uint8_t>& mask, const PixelShift& shift,
                   double clip, std::vector<float>& diffs, std::vector<float>& work, int stride = 1) {
  Candidate c;
  c.shift = shift;
  GatherDifferences(pair, mask, shift, stride, diffs);
  c.pixels = static_cast<std::int64_t>(diffs.size());
  if (diffs.empty()) return c;
  const VerticalFit fit = FitClippedL1Offset(diffs, clip, work);
  c.dz = fit.dz;
  c.objective = fit.mean_clipped_abs;
  return c;
}

// Smaller objective wins; ties go to the smaller shift, so a flat objective keeps the identity.
bool Better(const Candidate& a, const Candidate& b) {
  if (a.objective != b.objective) return a.objective < b.objective;
  return std::hypot(a.shift.u, a.shift.v) < std::hypot(b.shift.u, b.shift.v);
}

int SearchRadiusPx(double radius_m, double pixel_m) {
  return static_cast<int>(std::ceil(radius_m / pixel_m - 1e-9));
}

// ---- dsmr (Sat-NeRF / EOGS) ---------------------------------------------------------------------------------

struct Plane {
  int width = 0, height = 0;
  std::vector<float> z;
  float at(int r, int c) const { return z[static_cast<std::size_t>(r) * width + c]; }
};

// Half-size plane, each pixel the mean of the finite values of its 2x2 block (NaN when none).
Plane Downsample2x(const Plane& p) {
  Plane out;
  out.width = (p.width + 1) / 2;
  out.height = (p.height + 1) / 2;
  out.z.assign(static_cast<std::size_t>(out.width) * out.height, kNaN);
  for (int r = 0; r < out.height; ++r) {
    for (int c = 0; c < out.width; ++c) {
      double sum = 0;
      int n = 0;
      for (int dr = 0; dr < 2; ++dr) {
        for (int dc = 0; dc < 2; ++dc) {
          const int rr = 2 * r + dr, cc = 2 * c + dc;
          if (rr >= p.height || cc >= p.width) continue;
          const float v = p.at(rr, cc);
          if (std::isfinite(v)) {
            sum += v;
            ++n;
          }
        }
      }
      if (n > 0) out.z[static_cast<std::size_t>(r) * out.width + c] = static_cast<float>(sum / n);
    }
  }
  return out;
}

// Statistics of gt(r, c) against pred(r + dy, c + dx) over the pixels where both are finite.
struct Overlap {
  double mean_gt = 0, mean_pred = 0, sigma_gt = 0, sigma_pred = 0, covariance = 0;
  std::int64_t count = 0;
};

Overlap OverlapStats(const Plane& gt, const Plane& pred, int dx, int dy) {
  Overlap o;
  const int r0 = std::max(0, -dy), r1 = std::min(gt.height, pred.height - dy);
  const int c0 = std::max(0, -dx), c1 = std::min(gt.width, pred.width - dx);
  for (int r = r0; r < r1; ++r) {
    for (int c = c0; c < c1; ++c) {
      const float g = gt.at(r, c), p = pred.at(r + dy, c + dx);
      if (!std::isfinite(g) || !std::isfinite(p)) continue;
      o.mean_gt += g;
      o.mean_pred += p;
      ++o.count;
    }
  }
  if (o.count == 0) return o;
  o.mean_gt /= double(o.count);
  o.mean_pred /= double(o.count);
  for (int r = r0; r < r1; ++r) {
    for (int c = c0; c < c1; ++c) {
      const float g = gt.at(r, c), p = pred.at(r + dy, c + dx);
      if (!std::isfinite(g) || !std::isfinite(p)) continue;
      const double a = g - o.mean_gt, b = p - o.mean_pred;
      o.sigma_gt += a * a;
      o.sigma_pred += b * b;
      o.covariance += a * b;
    }
  }
  o.sigma_gt = std::sqrt(o.sigma_gt / double(o.count));
  o.sigma_pred = std::sqrt(o.sigma_pred / double(o.count));
  o.covariance /= double(o.count);
  return o;
}

std::pair<int, int> NccSearch(const Plane& gt, const Plane& pred, int range, int init_dx, int init_dy) {
  std::pair<int, int> best{init_dx, init_dy};
  double best_ncc = -std::numeric_limits<double>::infinity();
  for (int dy = init_dy - range; dy <= init_dy + range; ++dy) {
    for (int dx = init_dx - range; dx <= init_dx + range; ++dx) {
      const Overlap o = OverlapStats(gt, pred, dx, dy);
      if (o.count == 0) continue;
      const double ncc = o.covariance / (o.sigma_gt * o.sigma_pred + kDsmrNccEpsilon);
      if (ncc > best_ncc) {
        best_ncc = ncc;
        best = {dx, dy};
      }
    }
  }
  return best;
}

// Coarse to fine: halve both planes while the short side is over 100 px, search +-5 px at each level around
// the doubled estimate of the level below.
std::pair<int, int> PyramidNcc(const Plane& gt, const Plane& pred) {
  if (std::min(gt.width, gt.height) > kDsmrMinPyramidSidePx) {
    auto [dx, dy] = PyramidNcc(Downsample2x(gt), Downsample2x(pred));
    return NccSearch(gt, pred, kDsmrSearchRangePx, 2 * dx, 2 * dy);
  }
  return NccSearch(gt, pred, kDsmrSearchRangePx, 0, 0);
}

}  // namespace

void DsmScoreOptions::Check() const {
  if (!(error_clip_m > 0)) Fail("DSM evaluation: error clip must be positive, got {}", error_clip_m);
  if (!(search_radius_m >= 0)) Fail("DSM evaluation: search radius must be >= 0 m, got {}", search_radius_m);
  if (!(completeness_threshold_m > 0)) {
    Fail("DSM evaluation: completeness threshold must be positive, got {}", completeness_threshold_m);
  }
  if (coarse_stride_px < 1) Fail("DSM evaluation: coarse search stride must be >= 1 px, got {}", coarse_stride_px);
  if (!(subpixel_step_px > 0 && subpixel_step_px <= 0.5)) {
    Fail("DSM evaluation: sub-pixel step must be in (0, 0.5] px, got {}", subpixel_step_px);
  }
  if (!(near_building_m >= 0)) Fail("DSM evaluation: near-building band must be >= 0 m, got {}", near_building_m);
}

void DsmPair::Check() const {
  SATSPLAT_CHECK(width > 0 && height > 0, "empty ground-truth grid {}x{}", width, height);
  SATSPLAT_CHECK(pixel_x_m > 0 && pixel_y_m > 0, "pixel size must be positive, got {} x {}", pixel_x_m, pixel_y_m);
  SATSPLAT_CHECK(margin_px >= 0, "negative margin {}", margin_px);
  const std::size_t n = static_cast<std::size_t>(width) * height;
  SATSPLAT_CHECK(gt.size() == n, "ground truth has {} values for {}x{}", gt.size(), width, height);
  SATSPLAT_CHECK(pred.size() == static_cast<std::size_t>(pred_width()) * pred_height(),
                 "prediction has {} values for the {}x{} extended grid", pred.size(), pred_width(), pred_height());
  SATSPLAT_CHECK(water.empty() || water.size() == n, "water mask has {} values for {}", water.size(), n);
  SATSPLAT_CHECK(building.empty() || building.size() == n, "building mask has {} values for {}", building.size(),
                 n);
}

int RequiredMarginPx(const DsmScoreOptions& options, double pixel_x_m, double pixel_y_m) {
  return std::max(SearchRadiusPx(options.search_radius_m, pixel_x_m),
                  SearchRadiusPx(options.search_radius_m, pixel_y_m)) +
         kRegistrationExtraMarginPx;
}

VerticalFit FitClippedL1Offset(const std::vector<float>& d, double clip, std::vector<float>& work) {
  if (d.empty()) Fail("vertical offset: no height differences to fit");
  work.assign(d.begin(), d.end());
  double dz = -Median(work);
  double objective = MeanClippedAbs(d, dz, clip);
  // Majorise-minimise: with S the pixels inside the clip at dz, sum_S |d + z| + clip * |not S| bounds the
  // clipped objective from above and touches it at dz; its minimiser is -median(d_S).
  for (int it = 0; it < kMaxVerticalIterations; ++it) {
    work.clear();
    for (const float x : d) {
      if (std::abs(double(x) + dz) < clip) work.push_back(x);
    }
    if (work.empty()) break;
    const double next = -Median(work);
    if (next == dz) break;
    const double next_objective = MeanClippedAbs(d, next, clip);
    if (!(next_objective < objective)) break;
    dz = next;
    objective = next_objective;
  }
  return {dz, objective};
}

Registration RegisterDsm(const DsmPair& pair, const std::vector<std::uint8_t>& mask,
                         const DsmScoreOptions& options) {
  pair.Check();
  options.Check();
  const int rx = SearchRadiusPx(options.search_radius_m, pair.pixel_x_m);
  const int ry = SearchRadiusPx(options.search_radius_m, pair.pixel_y_m);
  const int need = std::max(rx, ry) + (options.subpixel ? kRegistrationExtraMarginPx : 0);
  SATSPLAT_CHECK(pair.margin_px >= need, "prediction margin {} px is under the {} px the search needs",
                 pair.margin_px, need);
  const double clip = options.error_clip_m;

  // Integer search: every shift in the window, each with its own clipped-L1 dz; on large masks first on every
  // coarse_stride_px-th row and column, then on all pixels around the best coarse shifts.
  const std::int64_t mask_pixels = std::count(mask.begin(), mask.end(), std::uint8_t{1});
  const bool coarse = options.coarse_stride_px > 1 && mask_pixels >= options.coarse_min_pixels;
  const int nu = 2 * rx + 1, nv = 2 * ry + 1;
  std::vector<Candidate> grid(static_cast<std::size_t>(nu) * nv);
#pragma omp parallel
  {
    std::vector<float> diffs, work;
#pragma omp for schedule(dynamic)
    for (int k = 0; k < nu * nv; ++k) {
      const PixelShift s{double(k % nu - rx), double(k / nu - ry)};
      grid[static_cast<std::size_t>(k)] =
          Evaluate(pair, mask, s, clip, diffs, work, coarse ? options.coarse_stride_px : 1);
    }
  }
  if (coarse) {
    std::int64_t coarse_max = 0;
    for (const Candidate& c : grid) coarse_max = std::max(coarse_max, c.pixels);
    std::vector<Candidate> ranked;
    for (const Candidate& c : grid) {
      if (double(c.pixels) >= kMinOverlapFraction * double(coarse_max)) ranked.push_back(c);
    }
    const std::size_t keep = std::min<std::size_t>(kCoarseCandidates, ranked.size());
    std::partial_sort(ranked.begin(), ranked.begin() + static_cast<std::ptrdiff_t>(keep), ranked.end(), Better);
    std::vector<PixelShift> fine;
    for (std::size_t i = 0; i < keep; ++i) {
      for (int dv = -1; dv <= 1; ++dv) {
        for (int du = -1; du <= 1; ++du) {
          const PixelShift s{ranked[i].shift.u + du, ranked[i].shift.v + dv};
          if (std::abs(s.u) > rx || std::abs(s.v) > ry) continue;
          const bool seen =
              std::any_of(fine.begin(), fine.end(), [&](const PixelShift& f) { return f.u == s.u && f.v == s.v; });
          if (!seen) fine.push_back(s);
        }
      }
    }
    grid.assign(fine.size(), Candidate{});
#pragma omp parallel
    {
      std::vector<float> diffs, work;
#pragma omp for schedule(dynamic)
      for (int k = 0; k < static_cast<int>(fine.size()); ++k) {
        grid[static_cast<std::size_t>(k)] =
            Evaluate(pair, mask, fine[static_cast<std::size_t>(k)], clip, diffs, work);
      }
    }
  }
  std::int64_t max_pixels = 0;
  for (const Candidate& c : grid) max_pixels = std::max(max_pixels, c.pixels);
  if (max_pixels == 0) Fail("registration: the prediction has no valid pixel over the evaluated ground truth");
  const auto enough = [&](const Candidate& c) {
    return double(c.pixels) >= kMinOverlapFraction * double(max_pixels);
  };
  Candidate best;
  for (const Candidate& c : grid) {
    if (enough(c) && (best.pixels == 0 || Better(c, best))) best = c;
  }

  // Sub-pixel: compass search on bilinear resamplings, within one pixel of the integer optimum.
  if (options.subpixel) {
    const PixelShift centre = best.shift;
    std::vector<float> diffs, work;
    double step = kSubpixelInitialStepPx;
    while (step >= options.subpixel_step_px) {
      Candidate round_best = best;
      for (int dv = -1; dv <= 1; ++dv) {
        for (int du = -1; du <= 1; ++du) {
          if (du == 0 && dv == 0) continue;
          const PixelShift s{best.shift.u + du * step, best.shift.v + dv * step};
          if (std::abs(s.u - centre.u) > kSubpixelMaxDeviationPx ||
              std::abs(s.v - centre.v) > kSubpixelMaxDeviationPx) {
            continue;
          }
          const Candidate c = Evaluate(pair, mask, s, clip, diffs, work);
          if (enough(c) && c.objective < round_best.objective) round_best = c;
        }
      }
      if (round_best.objective < best.objective) {
        best = round_best;
      } else {
        step /= 2;
      }
    }
  }
  return {best.shift, best.dz, best.objective, best.pixels};
}

DsmScore ScoreAtOffset(const DsmPair& pair, const std::vector<std::uint8_t>& mask, const PixelShift& shift,
                       double dz, const DsmScoreOptions& options) {
  pair.Check();
  DsmScore s;
  s.offset_px = shift;
  s.offset_m = {shift.u * pair.pixel_x_m, -shift.v * pair.pixel_y_m, dz};
  const double clip = options.error_clip_m;
  const ShiftedPrediction pred(pair, shift);
  std::vector<float> abs_clipped;
  double sum_abs = 0, sum_sq = 0, sum_abs_unreg = 0, sum_signed = 0;
  std::int64_t unreg_count = 0, complete = 0;
  for (int r = 0; r < pair.height; ++r) {
    for (int c = 0; c < pair.width; ++c) {
      const std::size_t i = static_cast<std::size_t>(r) * pair.width + c;
      if (!mask[i]) continue;
      ++s.evaluated_pixels;
      const float g = pair.gt[i];
      const float p0 = pair.PredAt(r, c);
      if (std::isfinite(p0)) {
        sum_abs_unreg += std::min(std::abs(double(p0) - g), clip);
        ++unreg_count;
      }
      const float p = pred.At(r, c);
      if (!std::isfinite(p)) continue;
      const double e = double(p) + dz - g;
      const double ec = std::clamp(e, -clip, clip);
      sum_abs += std::abs(ec);
      sum_signed += ec;
      sum_sq += ec * ec;
      abs_clipped.push_back(static_cast<float>(std::abs(ec)));
      if (std::abs(e) < options.completeness_threshold_m) ++complete;
    }
  }
  s.scored_pixels = static_cast<std::int64_t>(abs_clipped.size());
  const double nan = std::numeric_limits<double>::quiet_NaN();
  s.mae_m = unreg_count > 0 ? sum_abs_unreg / double(unreg_count) : nan;
  if (s.scored_pixels > 0) {
    s.mae_reg_m = sum_abs / double(s.scored_pixels);
    s.rmse_m = std::sqrt(sum_sq / double(s.scored_pixels));
    s.median_ae_m = Median(abs_clipped);
    s.bias_m = sum_signed / double(s.scored_pixels);
  } else {
    s.mae_reg_m = s.rmse_m = s.median_ae_m = s.bias_m = nan;
  }
  s.completeness = s.evaluated_pixels > 0 ? double(complete) / double(s.evaluated_pixels) : 0.0;
  return s;
}

DsmrScore ScoreDsmr(const DsmPair& pair) {
  pair.Check();
  // As Sat-NeRF's dsm_pointwise_diff: the prediction cropped to the box with water set to NaN, the ground truth
  // as it is (its nodata NaN).
  Plane gt{pair.width, pair.height, pair.gt};
  Plane pred{pair.width, pair.height, std::vector<float>(pair.gt.size())};
  for (int r = 0; r < pair.height; ++r) {
    for (int c = 0; c < pair.width; ++c) {
      const std::size_t i = static_cast<std::size_t>(r) * pair.width + c;
      pred.z[i] = (!pair.water.empty() && pair.water[i]) ? kNaN : pair.PredAt(r, c);
    }
  }
  const auto [dx, dy] = PyramidNcc(gt, pred);
  const Overlap o = OverlapStats(gt, pred, dx, dy);
  if (o.count == 0) Fail("dsmr score: the prediction has no valid pixel over the ground truth");
  const double dz = o.mean_gt - o.mean_pred;
  double sum = 0;
  std::int64_t n = 0;
  const int r0 = std::max(0, -dy), r1 = std::min(gt.height, pred.height - dy);
  const int c0 = std::max(0, -dx), c1 = std::min(gt.width, pred.width - dx);
  for (int r = r0; r < r1; ++r) {
    for (int c = c0; c < c1; ++c) {
      const float g = gt.at(r, c), p = pred.at(r + dy, c + dx);
      if (!std::isfinite(g) || !std::isfinite(p)) continue;
      sum += std::abs(double(p) + dz - g);
      ++n;
    }
  }
  DsmrScore s;
  s.mae_m = sum / double(n);
  s.offset_px = {double(dx), double(dy)};
  s.offset_m = {dx * pair.pixel_x_m, -dy * pair.pixel_y_m, dz};
  s.scored_pixels = n;
  return s;
}

std::vector<std::uint8_t> NearBuildingMask(const std::vector<std::uint8_t>& building, int width, int height,
                                           double pixel_x_m, double pixel_y_m, double radius_m) {
  std::vector<std::uint8_t> near;
  if (building.empty()) return near;
  SATSPLAT_CHECK(building.size() == std::size_t(width) * std::size_t(height),
                 "building mask has {} pixels, the grid {} x {}", building.size(), width, height);
  near.assign(building.size(), 0);
  const int rx = int(std::floor(radius_m / pixel_x_m)), ry = int(std::floor(radius_m / pixel_y_m));
  const double r2 = radius_m * radius_m;
  // Disc offsets once; building pixels stamp their disc (the band is thin, so this is cheap).
  std::vector<std::pair<int, int>> disc;
  for (int dr = -ry; dr <= ry; ++dr)
    for (int dc = -rx; dc <= rx; ++dc)
      if (dc * pixel_x_m * dc * pixel_x_m + dr * pixel_y_m * dr * pixel_y_m <= r2) disc.emplace_back(dr, dc);
  const auto is_b = [&](int rr, int cc) {
    return rr < 0 || rr >= height || cc < 0 || cc >= width || building[std::size_t(rr) * width + cc];
  };
  for (int r = 0; r < height; ++r) {
    for (int c = 0; c < width; ++c) {
      if (!building[std::size_t(r) * width + c]) continue;
      // The building pixel nearest a non-building one always has a non-building 4-neighbour (a step towards it
      // is closer), so interior pixels, whose 4 neighbours are all buildings, need not stamp.
      if (is_b(r - 1, c) && is_b(r + 1, c) && is_b(r, c - 1) && is_b(r, c + 1)) continue;
      for (const auto& [dr, dc] : disc) {
        const int rr = r + dr, cc = c + dc;
        if (rr < 0 || rr >= height || cc < 0 || cc >= width) continue;
        const std::size_t j = std::size_t(rr) * width + cc;
        if (!building[j]) near[j] = 1;
      }
    }
  }
  return near;
}

DsmEvaluation EvaluateDsm(const DsmPair& pair, const DsmScoreOptions& options) {
  pair.Check();
  options.Check();
  const std::size_t n = pair.gt.size();
  std::vector<std::uint8_t> mask(n, 0);
  std::int64_t valid = 0, overlap = 0;
  for (std::size_t i = 0; i < n; ++i) {
    mask[i] = std::isfinite(pair.gt[i]) && (pair.water.empty() || !pair.water[i]);
    valid += mask[i];
  }
  if (valid == 0) Fail("no valid ground-truth pixel to evaluate (all nodata or water)");
  for (int r = 0; r < pair.height; ++r) {
    for (int c = 0; c < pair.width; ++c) {
      overlap += mask[static_cast<std::size_t>(r) * pair.width + c] && std::isfinite(pair.PredAt(r, c));
    }
  }
  if (overlap == 0) Fail("the prediction has no valid pixel over the valid ground truth");

  DsmEvaluation ev;
  const Registration reg = RegisterDsm(pair, mask, options);
  ev.scene = ScoreAtOffset(pair, mask, reg.shift, reg.dz, options);

  if (!pair.building.empty()) {
    std::vector<std::uint8_t> bmask(n, 0);
    std::int64_t count = 0;
    for (std::size_t i = 0; i < n; ++i) {
      bmask[i] = mask[i] && pair.building[i];
      count += bmask[i];
    }
    if (count > 0) {
      if (options.buildings_own_offset) {
        const Registration breg = RegisterDsm(pair, bmask, options);
        ev.buildings = ScoreAtOffset(pair, bmask, breg.shift, breg.dz, options);
      } else {
        ev.buildings = ScoreAtOffset(pair, bmask, reg.shift, reg.dz, options);
      }
    }
  }
  if (!pair.building.empty() && options.near_building_m > 0) {
    const std::vector<std::uint8_t> near = NearBuildingMask(pair.building, pair.width, pair.height, pair.pixel_x_m,
                                                            pair.pixel_y_m, options.near_building_m);
    std::vector<std::uint8_t> nmask(n, 0), omask(n, 0);
    std::int64_t near_count = 0, open_count = 0;
    for (std::size_t i = 0; i < n; ++i) {
      nmask[i] = mask[i] && near[i];
      omask[i] = mask[i] && !near[i] && !pair.building[i];
      near_count += nmask[i];
      open_count += omask[i];
    }
    if (near_count > 0) ev.near_buildings = ScoreAtOffset(pair, nmask, reg.shift, reg.dz, options);
    if (open_count > 0) ev.open_ground = ScoreAtOffset(pair, omask, reg.shift, reg.dz, options);
  }
  ev.dsmr = ScoreDsmr(pair);

  ev.registered_error.assign(n, kNaN);
  const ShiftedPrediction pred(pair, reg.shift);
  for (int r = 0; r < pair.height; ++r) {
    for (int c = 0; c < pair.width; ++c) {
      const std::size_t i = static_cast<std::size_t>(r) * pair.width + c;
      const float p = pred.At(r, c);
      if (mask[i] && std::isfinite(p))
        ev.registered_error[i] = static_cast<float>(double(p) + reg.dz - pair.gt[i]);
    }
  }
  return ev;
}

}  // namespace satsplat::eval
