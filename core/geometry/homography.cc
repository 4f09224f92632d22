#include "core/geometry/homography.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <sstream>

#include <Eigen/Dense>

#include "core/common/remainder.h"

#if defined(__x86_64__)
#include <immintrin.h>
#define REACQ_HAVE_AVX512_SCORING 1
#endif

namespace reacq {

Status RansacOptions::Check() const {
  if (num_iterations < 1) {
    return InvalidArgument("ransac.num_iterations (N) = " + std::to_string(num_iterations) +
                           " must be >= 1");
  }
  if (!(inlier_threshold_px > 0.0) || !std::isfinite(inlier_threshold_px)) {
    std::ostringstream m;
    m << "ransac.inlier_threshold_px (t_d) = " << inlier_threshold_px << " must be > 0";
    return InvalidArgument(m.str());
  }
  if (!(refit_threshold_px > 0.0)) {
    std::ostringstream m;
    m << "ransac.refit_threshold_px = " << refit_threshold_px << " must be > 0";
    return InvalidArgument(m.str());
  }
  if (!(simpler_model_fraction >= 0.0 && simpler_model_fraction <= 1.0)) {
    std::ostringstream m;
    m << "ransac.simpler_model_fraction = " << simpler_model_fraction << " must be in [0, 1]";
    return InvalidArgument(m.str());
  }
  if (simpler_model_max_unexplained < -1) {
    return InvalidArgument("ransac.simpler_model_max_unexplained = " +
                           std::to_string(simpler_model_max_unexplained) + " must be >= -1");
  }
  if (refit_rounds < 0) {
    return InvalidArgument("ransac.refit_rounds = " + std::to_string(refit_rounds) +
                           " must be >= 0");
  }
  return Status::Ok();
}

Status HomographySanityOptions::Check() const {
  if (!(min_area_ratio > 0.0) || !(max_area_ratio > min_area_ratio)) {
    std::ostringstream m;
    m << "sanity area ratio range [" << min_area_ratio << ", " << max_area_ratio
      << "] must satisfy 0 < min < max";
    return InvalidArgument(m.str());
  }
  if (!(min_inside_fraction >= 0.0 && min_inside_fraction <= 1.0)) {
    std::ostringstream m;
    m << "sanity.min_inside_fraction = " << min_inside_fraction << " must be in [0, 1]";
    return InvalidArgument(m.str());
  }
  if (!(max_depth_ratio == 0.0 || max_depth_ratio >= 1.0)) {
    std::ostringstream m;
    m << "sanity.max_depth_ratio = " << max_depth_ratio << " must be 0 (no limit) or >= 1";
    return InvalidArgument(m.str());
  }
  if (!(max_anisotropy == 0.0 || max_anisotropy >= 1.0)) {
    std::ostringstream m;
    m << "sanity.max_anisotropy = " << max_anisotropy << " must be 0 (no limit) or >= 1";
    return InvalidArgument(m.str());
  }
  return Status::Ok();
}

int CountDistinctPoints(const std::vector<cv::Point2d>& points, const std::vector<char>& mask,
                        double tolerance_px, int stop_at) {
  const double t2 = tolerance_px * tolerance_px;
  std::vector<cv::Point2d> seen;
  for (size_t i = 0; i < points.size(); ++i) {
    if (!mask.empty() && (i >= mask.size() || !mask[i])) continue;
    const cv::Point2d& p = points[i];
    const bool repeated = std::any_of(seen.begin(), seen.end(), [&](const cv::Point2d& q) {
      const cv::Point2d d = p - q;
      return d.x * d.x + d.y * d.y <= t2;
    });
    if (repeated) continue;
    seen.push_back(p);
    if (stop_at > 0 && static_cast<int>(seen.size()) >= stop_at) break;
  }
  return static_cast<int>(seen.size());
}

double Anisotropy(const Homography& h, const cv::Point2d& p) {
  const double w = h(2, 0) * p.x + h(2, 1) * p.y + h(2, 2);
  if (!(std::abs(w) > 1e-12)) return std::numeric_limits<double>::infinity();
  const double x = (h(0, 0) * p.x + h(0, 1) * p.y + h(0, 2)) / w;
  const double y = (h(1, 0) * p.x + h(1, 1) * p.y + h(1, 2)) / w;
  // Jacobian of (x, y) with respect to the view point.
  const double a = (h(0, 0) - x * h(2, 0)) / w, b = (h(0, 1) - x * h(2, 1)) / w;
  const double c = (h(1, 0) - y * h(2, 0)) / w, d = (h(1, 1) - y * h(2, 1)) / w;
  // Singular values of [[a, b], [c, d]]: q + r and |q - r|.
  const double q = std::hypot((a + d) / 2, (c - b) / 2);
  const double r = std::hypot((a - d) / 2, (c + b) / 2);
  const double s_max = q + r, s_min = std::abs(q - r);
  if (!(s_min > 1e-12 * s_max) || !std::isfinite(s_max)) {
    return std::numeric_limits<double>::infinity();
  }
  return s_max / s_min;
}

cv::Point2d Apply(const Homography& h, const cv::Point2d& p) {
  const double w = h(2, 0) * p.x + h(2, 1) * p.y + h(2, 2);
  return {(h(0, 0) * p.x + h(0, 1) * p.y + h(0, 2)) / w,
          (h(1, 0) * p.x + h(1, 1) * p.y + h(1, 2)) / w};
}

Polygon Apply(const Homography& h, const Polygon& polygon) {
  Polygon out;
  out.reserve(polygon.size());
  for (const auto& p : polygon) out.push_back(Apply(h, p));
  return out;
}

namespace {

// Hartley normalisation: centroid to origin, mean distance sqrt(2).
Eigen::Matrix3d NormalisingTransform(const std::vector<cv::Point2d>& pts) {
  double mx = 0, my = 0;
  for (const auto& p : pts) {
    mx += p.x;
    my += p.y;
  }
  mx /= static_cast<double>(pts.size());
  my /= static_cast<double>(pts.size());
  double d = 0;
  for (const auto& p : pts) d += std::hypot(p.x - mx, p.y - my);
  d /= static_cast<double>(pts.size());
  const double s = d > 1e-12 ? std::sqrt(2.0) / d : 1.0;
  Eigen::Matrix3d t;
  t << s, 0, -s * mx, 0, s, -s * my, 0, 0, 1;
  return t;
}

bool ToHomography(const Eigen::Matrix3d& m, Homography* out) {
  if (!m.allFinite()) return false;
  double scale = m(2, 2);
  if (std::abs(scale) < 1e-12) scale = m.norm();
  if (std::abs(scale) < 1e-300) return false;
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) (*out)(r, c) = m(r, c) / scale;
  }
  return std::isfinite((*out)(0, 0));
}

}  // namespace

bool FitHomography(const std::vector<cv::Point2d>& from, const std::vector<cv::Point2d>& to,
                   Homography* to_from) {
  const size_t n = from.size();
  if (n < 4 || to.size() != n) return false;
  const Eigen::Matrix3d tf = NormalisingTransform(from);
  const Eigen::Matrix3d tt = NormalisingTransform(to);
  Eigen::Matrix<double, 9, 9> ata = Eigen::Matrix<double, 9, 9>::Zero();
  for (size_t i = 0; i < n; ++i) {
    const double x = tf(0, 0) * from[i].x + tf(0, 2);
    const double y = tf(1, 1) * from[i].y + tf(1, 2);
    const double u = tt(0, 0) * to[i].x + tt(0, 2);
    const double v = tt(1, 1) * to[i].y + tt(1, 2);
    Eigen::Matrix<double, 9, 1> r1, r2;
    r1 << -x, -y, -1, 0, 0, 0, u * x, u * y, u;
    r2 << 0, 0, 0, -x, -y, -1, v * x, v * y, v;
    ata.noalias() += r1 * r1.transpose();
    ata.noalias() += r2 * r2.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix<double, 9, 9>> solver(ata);
  if (solver.info() != Eigen::Success) return false;
  const Eigen::Matrix<double, 9, 1> h = solver.eigenvectors().col(0);
  // For a minimal sample the null space must be one-dimensional.
  if (n == 4 && solver.eigenvalues()(1) < 1e-12 * std::max(1.0, solver.eigenvalues()(8))) {
    return false;
  }
  Eigen::Matrix3d hn;
  hn << h(0), h(1), h(2), h(3), h(4), h(5), h(6), h(7), h(8);
  const Eigen::Matrix3d m = tt.inverse() * hn * tf;
  return ToHomography(m, to_from);
}

namespace {

// The 3x3 adjugate (transposed cofactors): inverse times determinant.
Eigen::Matrix3d Adjugate(const Eigen::Matrix3d& m) {
  Eigen::Matrix3d a;
  a(0, 0) = m(1, 1) * m(2, 2) - m(1, 2) * m(2, 1);
  a(0, 1) = m(0, 2) * m(2, 1) - m(0, 1) * m(2, 2);
  a(0, 2) = m(0, 1) * m(1, 2) - m(0, 2) * m(1, 1);
  a(1, 0) = m(1, 2) * m(2, 0) - m(1, 0) * m(2, 2);
  a(1, 1) = m(0, 0) * m(2, 2) - m(0, 2) * m(2, 0);
  a(1, 2) = m(0, 2) * m(1, 0) - m(0, 0) * m(1, 2);
  a(2, 0) = m(1, 0) * m(2, 1) - m(1, 1) * m(2, 0);
  a(2, 1) = m(0, 1) * m(2, 0) - m(0, 0) * m(2, 1);
  a(2, 2) = m(0, 0) * m(1, 1) - m(0, 1) * m(1, 0);
  return a;
}

// The matrix taking the projective basis e0, e1, e2, (1,1,1) to the four points, up to scale;
// false when three of them are (nearly) collinear. Coordinates are centred and scaled first so
// that the tolerance does not depend on where the points are in the image.
bool BasisToPoints(const cv::Point2d p[4], double cx, double cy, double s, Eigen::Matrix3d* out) {
  Eigen::Matrix3d m;
  for (int k = 0; k < 3; ++k) {
    m(0, k) = (p[k].x - cx) * s;
    m(1, k) = (p[k].y - cy) * s;
    m(2, k) = 1.0;
  }
  const Eigen::Vector3d q((p[3].x - cx) * s, (p[3].y - cy) * s, 1.0);
  const Eigen::Matrix3d adj = Adjugate(m);
  const double det = m.row(0).dot(adj.col(0));
  // lambda = m^-1 q; each lambda_k * det is the (doubled) signed area of a triangle of three of
  // the points, so a small one means three collinear points.
  const Eigen::Vector3d lambda_det = adj * q;
  const double tol = 1e-9;
  if (std::abs(det) < tol || std::abs(lambda_det(0)) < tol || std::abs(lambda_det(1)) < tol ||
      std::abs(lambda_det(2)) < tol) {
    return false;
  }
  *out = m * lambda_det.asDiagonal();  // the common factor 1/det does not matter
  return true;
}

void CentreAndScale(const cv::Point2d p[4], double* cx, double* cy, double* s) {
  *cx = 0.25 * (p[0].x + p[1].x + p[2].x + p[3].x);
  *cy = 0.25 * (p[0].y + p[1].y + p[2].y + p[3].y);
  double d = 0.0;
  for (int k = 0; k < 4; ++k) d += std::abs(p[k].x - *cx) + std::abs(p[k].y - *cy);
  *s = d > 1e-12 ? 8.0 / d : 1.0;  // mean |dx| + |dy| becomes 2
}

}  // namespace

bool HomographyFromFourPoints(const cv::Point2d from[4], const cv::Point2d to[4],
                              Homography* to_from) {
  double fx, fy, fs, tx, ty, ts;
  CentreAndScale(from, &fx, &fy, &fs);
  CentreAndScale(to, &tx, &ty, &ts);
  Eigen::Matrix3d a, b;
  if (!BasisToPoints(from, fx, fy, fs, &a) || !BasisToPoints(to, tx, ty, ts, &b)) return false;
  // In normalised coordinates H_n = b a^-1; undo the normalisations: H = T_to^-1 H_n T_from.
  const Eigen::Matrix3d hn = b * Adjugate(a);
  Eigen::Matrix3d t_from, t_to_inv;
  t_from << fs, 0, -fs * fx, 0, fs, -fs * fy, 0, 0, 1;
  t_to_inv << 1.0 / ts, 0, tx, 0, 1.0 / ts, ty, 0, 0, 1;
  return ToHomography(t_to_inv * hn * t_from, to_from);
}

bool FitAffine(const std::vector<cv::Point2d>& from, const std::vector<cv::Point2d>& to,
               Homography* to_from) {
  const size_t n = from.size();
  if (n < 3 || to.size() != n) return false;
  Eigen::MatrixXd a(n, 3);
  Eigen::MatrixXd b(n, 2);
  for (size_t i = 0; i < n; ++i) {
    a.row(static_cast<Eigen::Index>(i)) << from[i].x, from[i].y, 1.0;
    b.row(static_cast<Eigen::Index>(i)) << to[i].x, to[i].y;
  }
  Eigen::ColPivHouseholderQR<Eigen::MatrixXd> qr(a);
  if (qr.rank() < 3) return false;
  const Eigen::MatrixXd x = qr.solve(b);  // 3 x 2
  *to_from = Homography(x(0, 0), x(1, 0), x(2, 0), x(0, 1), x(1, 1), x(2, 1), 0, 0, 1);
  return x.allFinite();
}

bool FitSimilarity(const std::vector<cv::Point2d>& from, const std::vector<cv::Point2d>& to,
                   Homography* to_from) {
  // Closed form (Umeyama without reflection) in complex form: to = s R from + t.
  const size_t n = from.size();
  if (n < 2 || to.size() != n) return false;
  cv::Point2d mf(0, 0), mt(0, 0);
  for (size_t i = 0; i < n; ++i) {
    mf += from[i];
    mt += to[i];
  }
  mf *= 1.0 / static_cast<double>(n);
  mt *= 1.0 / static_cast<double>(n);
  double sxx = 0, sxy = 0, var = 0;
  for (size_t i = 0; i < n; ++i) {
    const cv::Point2d p = from[i] - mf;
    const cv::Point2d q = to[i] - mt;
    sxx += p.x * q.x + p.y * q.y;  // real part of conj(p) q
    sxy += p.x * q.y - p.y * q.x;  // imaginary part
    var += p.x * p.x + p.y * p.y;
  }
  if (var < 1e-12) return false;
  const double a = sxx / var;  // s cos
  const double b = sxy / var;  // s sin
  *to_from = Homography(a, -b, mt.x - (a * mf.x - b * mf.y), b, a, mt.y - (b * mf.x + a * mf.y), 0,
                        0, 1);
  return std::isfinite(a) && std::isfinite(b);
}

namespace {

// SplitMix64: a tiny generator whose sequence is defined by the code here (std distributions
// are implementation-defined), so a seed gives the same samples on every platform.
class SplitMix64 {
 public:
  explicit SplitMix64(uint64_t seed) : state_(seed) {}
  uint64_t Next() {
    uint64_t z = (state_ += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }

 private:
  uint64_t state_;
};

// A sample's four triangles (0,1,2), (0,1,3), (0,2,3), (1,2,3) and their cross products.
constexpr int kTriangle[4][3] = {{0, 1, 2}, {0, 1, 3}, {0, 2, 3}, {1, 2, 3}};

struct SampleTriangles {
  double cross[4];
};

SampleTriangles Triangles(const cv::Point2d* p[4]) {
  SampleTriangles t;
  for (int k = 0; k < 4; ++k) {
    const cv::Point2d& a = *p[kTriangle[k][0]];
    const cv::Point2d& b = *p[kTriangle[k][1]];
    const cv::Point2d& c = *p[kTriangle[k][2]];
    t.cross[k] = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
  }
  return t;
}

// Three points are collinear when their triangle's cross product is below a thousandth of the
// square of the largest coordinate difference it is built from.
bool Degenerate(const cv::Point2d* p[4], const SampleTriangles& t) {
  for (int k = 0; k < 4; ++k) {
    const cv::Point2d& a = *p[kTriangle[k][0]];
    const cv::Point2d& b = *p[kTriangle[k][1]];
    const cv::Point2d& c = *p[kTriangle[k][2]];
    const double scale = std::max({std::abs(b.x - a.x), std::abs(b.y - a.y), std::abs(c.x - a.x),
                                   std::abs(c.y - a.y), 1e-9});
    if (std::abs(t.cross[k]) < 1e-3 * scale * scale) return true;
  }
  return false;
}

// The oriented quadrilaterals of a valid sample keep their turn directions under a
// homography that does not fold the plane (a cheap rejection of impossible samples).
bool SameOrientation(const SampleTriangles& a, const SampleTriangles& b) {
  for (int k = 0; k < 4; ++k) {
    if ((a.cross[k] > 0) != (b.cross[k] > 0)) return false;
  }
  return true;
}

// A sample is tried when neither side has three collinear points and both turn the same way.
// The orientation test goes first: it rejects most samples of chance correspondences (the bulk
// of the views of a large database), and the outcome is the same in either order.
bool UsableSample(const cv::Point2d* a[4], const cv::Point2d* b[4]) {
  const SampleTriangles ta = Triangles(a);
  const SampleTriangles tb = Triangles(b);
  return SameOrientation(ta, tb) && !Degenerate(a, ta) && !Degenerate(b, tb);
}

struct Score {
  int inliers = 0;
  double error = 0.0;  // summed over inliers, px
  bool Better(const Score& o) const {
    return inliers > o.inliers || (inliers == o.inliers && error < o.error);
  }
};

std::atomic<bool> vector_scoring_allowed{true};
static_assert(sizeof(cv::Point2d) == 2 * sizeof(double), "Point2d is read as x, y pairs");

#if defined(REACQ_HAVE_AVX512_SCORING)
bool CpuHasAvx512f() {
  static const bool has = __builtin_cpu_supports("avx512f");
  return has;
}

// ScoreHomography's loop for an ideal frame camera and no mask, eight correspondences at a time,
// into `score`; returns where the scalar loop goes on (the last n % 8, or where it stopped),
// with the same IEEE operations in the same order per correspondence (fp-contract off: GCC would
// otherwise fuse the multiply-adds, which AVX-512 machines have and the scalar build does not) and
// the errors summed in index order: the same Score bit for bit (homography_test). The early stop
// is checked every eight correspondences; once the bound fails it fails for good (inliers +
// remaining never grows), so a stopped score is still below the best. (GCC 12's 512-bit
// intrinsics trip -Wmaybe-uninitialized on their own internals.)
#pragma GCC diagnostic push
#if !defined(__clang__)
#pragma GCC diagnostic ignored "-Wmaybe-uninitialized"
#endif
// Clang has no optimize attribute: the same contract is its fp pragma at the top of the body.
#if defined(__clang__)
__attribute__((target("avx512f")))
#else
__attribute__((target("avx512f"), optimize("fp-contract=off")))
#endif
size_t ScoreIdealAvx512(const double hv[9], const std::vector<cv::Point2d>& view_points,
                        const std::vector<cv::Point2d>& frame_points, double t2, int must_reach,
                        Score* score) {
#if defined(__clang__)
#pragma clang fp contract(off)
#endif
  Score& s = *score;
  const size_t n = view_points.size();
  const double* vp = reinterpret_cast<const double*>(view_points.data());
  const double* fp = reinterpret_cast<const double*>(frame_points.data());
  const __m512i even = _mm512_setr_epi64(0, 2, 4, 6, 8, 10, 12, 14);
  const __m512i odd = _mm512_setr_epi64(1, 3, 5, 7, 9, 11, 13, 15);
  const __m512d h00 = _mm512_set1_pd(hv[0]), h01 = _mm512_set1_pd(hv[1]),
                h02 = _mm512_set1_pd(hv[2]), h10 = _mm512_set1_pd(hv[3]),
                h11 = _mm512_set1_pd(hv[4]), h12 = _mm512_set1_pd(hv[5]),
                h20 = _mm512_set1_pd(hv[6]), h21 = _mm512_set1_pd(hv[7]),
                h22 = _mm512_set1_pd(hv[8]);
  const __m512d eps = _mm512_set1_pd(1e-12), tt = _mm512_set1_pd(t2);
  size_t i = 0;
  alignas(64) double err[8];
  for (; i + 8 <= n; i += 8) {
    if (s.inliers + static_cast<int>(n - i) < must_reach) return i;
    const __m512d va = _mm512_loadu_pd(vp + 2 * i), vb = _mm512_loadu_pd(vp + 2 * i + 8);
    const __m512d fa = _mm512_loadu_pd(fp + 2 * i), fb = _mm512_loadu_pd(fp + 2 * i + 8);
    const __m512d x = _mm512_permutex2var_pd(va, even, vb);
    const __m512d y = _mm512_permutex2var_pd(va, odd, vb);
    const __m512d w =
        _mm512_add_pd(_mm512_add_pd(_mm512_mul_pd(h20, x), _mm512_mul_pd(h21, y)), h22);
    const __mmask8 front = _mm512_cmp_pd_mask(w, eps, _CMP_GT_OQ);  // not behind the camera
    const __m512d qx = _mm512_div_pd(
        _mm512_add_pd(_mm512_add_pd(_mm512_mul_pd(h00, x), _mm512_mul_pd(h01, y)), h02), w);
    const __m512d qy = _mm512_div_pd(
        _mm512_add_pd(_mm512_add_pd(_mm512_mul_pd(h10, x), _mm512_mul_pd(h11, y)), h12), w);
    const __m512d dx = _mm512_sub_pd(qx, _mm512_permutex2var_pd(fa, even, fb));
    const __m512d dy = _mm512_sub_pd(qy, _mm512_permutex2var_pd(fa, odd, fb));
    const __m512d d2 = _mm512_add_pd(_mm512_mul_pd(dx, dx), _mm512_mul_pd(dy, dy));
    const __mmask8 in = front & _mm512_cmp_pd_mask(d2, tt, _CMP_LE_OQ);
    if (in == 0) continue;
    _mm512_store_pd(err, _mm512_sqrt_pd(d2));
    for (int k = 0; k < 8; ++k) {
      if (in & (1u << k)) {
        ++s.inliers;
        s.error += err[k];
      }
    }
  }
  return i;  // the last n % 8, if any, are the scalar loop's
}
#pragma GCC diagnostic pop
#endif

// Scores h; stops early once it cannot reach `best.inliers` (it could still tie, so the bound is
// strict). `mask`, when given, receives the inlier flags of a complete scoring.
Score ScoreHomography(const Homography& h, const std::vector<cv::Point2d>& view_points,
                      const std::vector<cv::Point2d>& frame_points,
                      const CameraCalibration& camera, double threshold, int must_reach,
                      std::vector<char>* mask) {
  Score s;
  const size_t n = view_points.size();
  const bool distort = !camera.IsIdeal() && camera.HasDistortion();
  const double t2 = threshold * threshold;
  // H unrolled into nine scalars: the scoring loop is the hot path of RANSAC.
  const double h00 = h(0, 0), h01 = h(0, 1), h02 = h(0, 2), h10 = h(1, 0), h11 = h(1, 1),
               h12 = h(1, 2), h20 = h(2, 0), h21 = h(2, 1), h22 = h(2, 2);
  size_t start = 0;  // correspondences already scored by the vector loop
#if defined(REACQ_HAVE_AVX512_SCORING)
  if (!distort && !mask && CpuHasAvx512f() &&
      vector_scoring_allowed.load(std::memory_order_relaxed)) {
    const double hv[9] = {h00, h01, h02, h10, h11, h12, h20, h21, h22};
    start = ScoreIdealAvx512(hv, view_points, frame_points, t2, must_reach, &s);
  }
#endif
  if (mask) mask->assign(n, 0);
  for (size_t i = start; i < n; ++i) {
    if (s.inliers + static_cast<int>(n - i) < must_reach) break;
    const cv::Point2d& p = view_points[i];
    const double w = h20 * p.x + h21 * p.y + h22;
    if (w <= 1e-12) continue;  // behind the camera
    cv::Point2d q((h00 * p.x + h01 * p.y + h02) / w, (h10 * p.x + h11 * p.y + h12) / w);
    if (distort) q = DistortPoint(camera, q);
    const double dx = q.x - frame_points[i].x;
    const double dy = q.y - frame_points[i].y;
    const double d2 = dx * dx + dy * dy;
    if (d2 <= t2) {
      ++s.inliers;
      s.error += std::sqrt(d2);
      if (mask) (*mask)[i] = 1;
    }
  }
  return s;
}

}  // namespace

bool AllowVectorRansacScoringForTesting(bool allowed) {
  vector_scoring_allowed.store(allowed, std::memory_order_relaxed);
#if defined(REACQ_HAVE_AVX512_SCORING)
  return CpuHasAvx512f();
#else
  return false;
#endif
}

RansacReport EstimateHomographyRansac(const std::vector<cv::Point2d>& view_points,
                                      const std::vector<cv::Point2d>& frame_points_undistorted,
                                      const std::vector<cv::Point2d>& frame_points,
                                      const CameraCalibration& frame_camera,
                                      const RansacOptions& options) {
  RansacReport report;
  const size_t n = view_points.size();
  if (n < 4 || frame_points_undistorted.size() != n || frame_points.size() != n) return report;

  SplitMix64 rng(options.seed ^ (0x5851F42D4C957F2Dull * static_cast<uint64_t>(n)));
  Score best;
  Homography best_h = Homography::eye();
  bool have = false;
  std::vector<cv::Point2d> from, to;
  // When there are no more distinct 4-point samples than iterations (n <= 12 at N = 600), every
  // sample is tried once, in a fixed order: the best hypothesis is found for certain, with fewer
  // trials than drawing N at random (a view with a dozen chance correspondences is the common
  // case in a large database).
  const double subsets = static_cast<double>(n) * (n - 1) * (n - 2) * (n - 3) / 24.0;
  const bool enumerate = subsets <= options.num_iterations;
  const int trials = enumerate ? static_cast<int>(subsets) : options.num_iterations;
  size_t idx[4] = {0, 1, 2, 3};
  // Uniform in [0, n): Next() % n (the modulo bias is negligible for n << 2^64).
  const ExactRemainder below_n(n);
  for (int trial = 0; trial < trials; ++trial) {
    ++report.num_trials;
    if (enumerate) {
      if (trial > 0) {  // next combination in lexicographic order
        int k = 3;
        while (idx[k] == n - 4 + static_cast<size_t>(k)) --k;
        ++idx[k];
        for (int j = k + 1; j < 4; ++j) idx[j] = idx[j - 1] + 1;
      }
    } else {
      for (int k = 0; k < 4; ++k) {
        bool fresh;
        do {
          idx[k] = below_n(rng.Next());
          fresh = true;
          for (int j = 0; j < k; ++j) fresh = fresh && idx[j] != idx[k];
        } while (!fresh);
      }
    }
    const cv::Point2d* a[4];
    const cv::Point2d* b[4];
    for (int k = 0; k < 4; ++k) {
      a[k] = &view_points[idx[k]];
      b[k] = &frame_points_undistorted[idx[k]];
    }
    if (!UsableSample(a, b)) continue;
    const cv::Point2d sample_from[4] = {*a[0], *a[1], *a[2], *a[3]};
    const cv::Point2d sample_to[4] = {*b[0], *b[1], *b[2], *b[3]};
    Homography h;
    if (!HomographyFromFourPoints(sample_from, sample_to, &h)) continue;
    const Score s = ScoreHomography(h, view_points, frame_points, frame_camera,
                                    options.inlier_threshold_px, have ? best.inliers : 0, nullptr);
    if (!have || s.Better(best)) {
      best = s;
      best_h = h;
      have = true;
    }
  }
  if (!have || best.inliers < 4) return report;

  // Refit on the inliers (least squares). Each round fits the inliers that lie within
  // refit_threshold_px of the current model (all inliers when fewer than 8 do), then re-scores at
  // t_d. The refit is the result (ALGORITHM.md: "then refit it on all inliers"), unless it loses
  // more than a twentieth of the inliers, which only a degenerate inlier set does.
  std::vector<char> mask;
  ScoreHomography(best_h, view_points, frame_points, frame_camera, options.inlier_threshold_px, 0,
                  &mask);
  // Converged when the set to fit is the one just fitted. (Comparing the t_d masks instead stopped
  // after one round whenever the loose inlier set was stable, so the tight set never followed the
  // refit: homography_test RansacSweepTest, 60% outliers and 2 px noise.)
  std::vector<char> fitted;
  // The tight threshold adapts to the noise: three robust sigmas of the current inliers' residuals
  // (median 2-D residual = 1.177 sigma for Gaussian noise), at least refit_threshold_px and at
  // most t_d, so noisy matches are not truncated into a biased fit (RansacSweepTest, 2 px noise).
  auto tight_threshold = [&](const Homography& h, const std::vector<char>& inliers) {
    std::vector<double> r;
    for (size_t i = 0; i < n; ++i) {
      if (!inliers[i]) continue;
      cv::Point2d q = Apply(h, view_points[i]);
      if (!frame_camera.IsIdeal()) q = DistortPoint(frame_camera, q);
      r.push_back(std::hypot(q.x - frame_points[i].x, q.y - frame_points[i].y));
    }
    double t = options.refit_threshold_px;
    if (!r.empty()) {
      std::nth_element(r.begin(), r.begin() + static_cast<std::ptrdiff_t>(r.size() / 2), r.end());
      t = std::max(t, 3.0 * r[r.size() / 2] / 1.177);
    }
    return std::min(t, options.inlier_threshold_px);
  };
  double tight = tight_threshold(best_h, mask);
  for (int round = 0; round < options.refit_rounds; ++round) {
    tight = tight_threshold(best_h, mask);
    std::vector<char> tight_mask;
    const Score tight_score = ScoreHomography(best_h, view_points, frame_points, frame_camera,
                                              tight, 0, &tight_mask);
    const std::vector<char>& use = tight_score.inliers >= 8 ? tight_mask : mask;
    if (use == fitted) break;
    fitted = use;
    from.clear();
    to.clear();
    for (size_t i = 0; i < n; ++i) {
      if (use[i]) {
        from.push_back(view_points[i]);
        to.push_back(frame_points_undistorted[i]);
      }
    }
    Homography h;
    if (!FitHomography(from, to, &h)) break;
    std::vector<char> new_mask;
    const Score s = ScoreHomography(h, view_points, frame_points, frame_camera,
                                    options.inlier_threshold_px, 0, &new_mask);
    if (20 * s.inliers < 19 * best.inliers) break;
    best = s;
    best_h = h;
    mask.swap(new_mask);
  }
  // Model selection: prefer a lower-order model that explains the tight inliers as well.
  if (options.simpler_model_fraction > 0.0) {
    from.clear();
    to.clear();
    for (size_t i = 0; i < n; ++i) {
      if (mask[i]) {
        from.push_back(view_points[i]);
        to.push_back(frame_points_undistorted[i]);
      }
    }
    const Score h_tight =
        ScoreHomography(best_h, view_points, frame_points, frame_camera, tight, 0, nullptr);
    double need = options.simpler_model_fraction * h_tight.inliers;
    if (options.simpler_model_max_unexplained >= 0) {
      need = std::max(need,
                      static_cast<double>(h_tight.inliers - options.simpler_model_max_unexplained));
    }
    Homography candidates[2];
    const bool ok[2] = {FitSimilarity(from, to, &candidates[0]), FitAffine(from, to, &candidates[1])};
    for (int m = 0; m < 2; ++m) {
      if (!ok[m]) continue;
      // Re-fit the simpler model on its own tight inliers once (the H inliers seed it).
      const Score s_tight = ScoreHomography(candidates[m], view_points, frame_points, frame_camera,
                                            tight, 0, nullptr);
      if (s_tight.inliers >= need) {
        std::vector<char> m_mask;
        const Score s = ScoreHomography(candidates[m], view_points, frame_points, frame_camera,
                                        options.inlier_threshold_px, 0, &m_mask);
        best = s;
        best_h = candidates[m];
        mask.swap(m_mask);
        report.model_dof = m == 0 ? 4 : 6;
        break;
      }
    }
  }
  report.success = true;
  report.frame_from_view = best_h;
  report.inlier_mask = std::move(mask);
  report.num_inliers = best.inliers;
  report.mean_error_px = best.inliers > 0 ? best.error / best.inliers : 0.0;
  return report;
}

double LinearScale(const Homography& h, const cv::Point2d& at) {
  const double w = h(2, 0) * at.x + h(2, 1) * at.y + h(2, 2);
  if (std::abs(w) < 1e-12) return std::numeric_limits<double>::infinity();
  const double u = (h(0, 0) * at.x + h(0, 1) * at.y + h(0, 2)) / w;
  const double v = (h(1, 0) * at.x + h(1, 1) * at.y + h(1, 2)) / w;
  const double j00 = (h(0, 0) - u * h(2, 0)) / w;
  const double j01 = (h(0, 1) - u * h(2, 1)) / w;
  const double j10 = (h(1, 0) - v * h(2, 0)) / w;
  const double j11 = (h(1, 1) - v * h(2, 1)) / w;
  return std::sqrt(std::abs(j00 * j11 - j01 * j10));
}

double SymmetricScale(const Homography& h, const cv::Point2d& at) {
  const double s = LinearScale(h, at);
  if (!(s > 0.0) || !std::isfinite(s)) return std::numeric_limits<double>::infinity();
  return std::max(s, 1.0 / s);
}

std::string HomographyDegeneracy(const Homography& frame_from_view, const Polygon& view_gesture,
                                 int frame_width, int frame_height,
                                 const HomographySanityOptions& options) {
  const Polygon hull = ConvexHull(view_gesture);
  if (hull.size() < 3) return "view gesture has no area";
  for (int r = 0; r < 3; ++r) {
    for (int c = 0; c < 3; ++c) {
      if (!std::isfinite(frame_from_view(r, c))) return "non-finite homography";
    }
  }
  double w_min = std::numeric_limits<double>::infinity();
  double w_max = 0.0;
  for (const auto& p : hull) {
    const double w =
        frame_from_view(2, 0) * p.x + frame_from_view(2, 1) * p.y + frame_from_view(2, 2);
    if (w <= 1e-12) return "gesture maps behind the camera";
    w_min = std::min(w_min, w);
    w_max = std::max(w_max, w);
  }
  // w is affine in the view point: its extremes over the convex hull are at vertices.
  if (options.max_depth_ratio > 0.0 && w_max > options.max_depth_ratio * w_min) {
    std::ostringstream m;
    m << "depth ratio " << w_max / w_min << " across the gesture above "
      << options.max_depth_ratio;
    return m.str();
  }
  if (options.max_anisotropy > 0.0) {
    const double a = Anisotropy(frame_from_view, Centroid(hull));
    if (!(a <= options.max_anisotropy)) {
      std::ostringstream m;
      m << "anisotropy " << a << " across the gesture above " << options.max_anisotropy;
      return m.str();
    }
  }
  const Polygon projected = Apply(frame_from_view, hull);
  if (!IsConvex(projected)) return "projected gesture is not convex (folded)";
  const double view_area = SignedArea(hull);
  const double frame_area = SignedArea(projected);
  if ((view_area > 0) != (frame_area > 0)) return "homography mirrors the gesture";
  const double ratio = std::abs(frame_area) / std::abs(view_area);
  if (ratio < options.min_area_ratio || ratio > options.max_area_ratio) {
    std::ostringstream m;
    m << "area ratio " << ratio << " outside [" << options.min_area_ratio << ", "
      << options.max_area_ratio << "]";
    return m.str();
  }
  const Polygon frame_rect = RectPolygon(cv::Rect2d(0, 0, frame_width, frame_height));
  const double inside = ConvexIntersectionArea(projected, frame_rect) / std::abs(frame_area);
  if (inside < options.min_inside_fraction) {
    std::ostringstream m;
    m << "only " << inside << " of the projected gesture is inside the frame";
    return m.str();
  }
  return "";
}

}  // namespace reacq
