#include "segmentation/voxel_fit.h"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <limits>
#include <numeric>
#include <unordered_map>

#include <Eigen/Dense>
#if defined(__GNUC__) && defined(__x86_64__)
#include <immintrin.h>
#endif

#include "core/units.h"
#include "segmentation/anomaly_mask.h"
#include "segmentation/hole_model.h"
#include "segmentation/sampler.h"
#include "segmentation/voxel_model.h"

namespace tomosinter::refine_detail {
namespace {

// Pairs with a surface gap below this (voxels) may be joined by a neck (a neck needs contact; the
// margin covers the fit error of the starting spheres); other neighbours have no lens and no fillet.
constexpr double kNeckGap = 1.0;

// Voxels of the shell |q - c| - R in [-band, band] of a sphere, in raster order, each with the sum of
// its neighbours' blurred balls g (the blurred union of disjoint solids is the sum of their blurred
// indicators, so a neighbour that does not overlap the sphere is modelled exactly and none of its
// voxels is lost). Where two solids overlap or are joined by a neck the sum is wrong (lens counted
// twice, fillet missing): `zone_of` gets, per voxel, the nearest neighbour in the spheroidal
// coordinate s = |q - c| + |q - c_k| - R - R_k (s <= 0 in the lens, small on a neck's fillet, which
// lies between the two surfaces) and `zone_s` its s, for the neck-zone masking (MaskAnomalies);
// -1 where no neighbour is within s < s_max. Each row's x extent is solved from the two shell radii.
template <typename T>
std::vector<ShellVoxel> CollectShell(const Volume<T>& v, const Sampler<T>& smp, const std::vector<Neighbour>& nb,
                                     const std::vector<const NeighbourBall*>& balls, const Vec3& c, double radius,
                                     double band, double s_max, bool model, std::vector<std::int16_t>* zone_of,
                                     std::vector<float>* zone_s) {
  std::vector<ShellVoxel> out;
  zone_of->clear();
  zone_s->clear();
  const double r_out = radius + band, r_in = std::max(0.0, radius - band);
  const std::int64_t z_lo = std::max<std::int64_t>(0, static_cast<std::int64_t>(std::ceil(c.z() - r_out)));
  const std::int64_t z_hi = std::min<std::int64_t>(v.nz() - 1, static_cast<std::int64_t>(std::floor(c.z() + r_out)));
  const std::int64_t y_lo = std::max<std::int64_t>(0, static_cast<std::int64_t>(std::ceil(c.y() - r_out)));
  const std::int64_t y_hi = std::min<std::int64_t>(v.ny() - 1, static_cast<std::int64_t>(std::floor(c.y() + r_out)));
  const std::size_t expect = static_cast<std::size_t>(4.0 * kPi * radius * radius * 2.0 * band * 1.1) + 64;
  out.reserve(expect);
  zone_of->reserve(expect);
  zone_s->reserve(expect);
  struct Cut {
    double lo, hi;
    int k;
  };
  std::vector<Cut> cut;  // x intervals of this row within a neighbour's reach
  for (std::int64_t z = z_lo; z <= z_hi; ++z)
    for (std::int64_t y = y_lo; y <= y_hi; ++y) {
      const double dy = y - c.y(), dz = z - c.z();
      const double rho2 = dy * dy + dz * dz;
      if (rho2 > r_out * r_out) continue;
      const double w_out = std::sqrt(r_out * r_out - rho2);
      const double w_in = rho2 < r_in * r_in ? std::sqrt(r_in * r_in - rho2) : -1.0;
      cut.clear();
      for (std::size_t k = 0; k < nb.size(); ++k) {
        const Neighbour& n = nb[k];
        // Reach: the neighbour's blurred ball, or, for a neighbour that touches or overlaps (a neck
        // needs contact), its neck zone (s < s_max implies |q - c_k| < R_k + s_max + band).
        const bool touching = (n.centre - c).norm() - n.radius - radius < kNeckGap;
        const double reach = !model   ? n.radius + band
                             : touching ? n.radius + std::max(balls[k]->reach(), s_max + band)
                                        : n.radius + balls[k]->reach();
        const double e2 = reach * reach - (y - n.centre.y()) * (y - n.centre.y()) - (z - n.centre.z()) * (z - n.centre.z());
        if (e2 > 0) cut.push_back({n.centre.x() - std::sqrt(e2), n.centre.x() + std::sqrt(e2), static_cast<int>(k)});
      }
      const std::int64_t x_lo = std::max<std::int64_t>(0, static_cast<std::int64_t>(std::ceil(c.x() - w_out)));
      const std::int64_t x_hi = std::min<std::int64_t>(v.nx() - 1, static_cast<std::int64_t>(std::floor(c.x() + w_out)));
      for (std::int64_t x = x_lo; x <= x_hi; ++x) {
        const double dx = x - c.x();
        if (w_in > 0 && std::abs(dx) < w_in) {  // inside the inner radius: jump to the far side
          x = static_cast<std::int64_t>(std::ceil(c.x() + w_in)) - 1;
          continue;
        }
        double g = 0.0, best_s = s_max;
        int zone = -1;
        if (!model) {  // masking: voxels within R_k + band of a neighbour are left out
          bool masked = false;
          for (const Cut& iv : cut) masked = masked || (x > iv.lo && x < iv.hi);
          if (masked) continue;
        } else if (!cut.empty()) {
          const double u = std::sqrt(dx * dx + rho2);
          for (const Cut& iv : cut) {
            if (x <= iv.lo || x >= iv.hi) continue;
            const Neighbour& n = nb[iv.k];
            const double uk = (Vec3(x, y, z) - n.centre).norm();
            g += balls[iv.k]->At(uk - n.radius);
            const double sk = u + uk - radius - n.radius;  // >= s_max for a neighbour that does not touch
            if (sk < best_s) best_s = sk, zone = iv.k;
          }
        }
        out.push_back({static_cast<float>(dx), static_cast<float>(dy), static_cast<float>(dz),
                       static_cast<float>(smp.Voxel(x, y, z)), static_cast<float>(g)});
        zone_of->push_back(static_cast<std::int16_t>(zone));
        zone_s->push_back(static_cast<float>(best_s));
      }
    }
  return out;
}


// Normal equations of the blurred-ball model A + B (ball + g) over the voxels
// (g: the neighbours' modelled solid); p = (offset of the centre from the shell's origin, R, A, B, sigma). scale > 0: Tukey loss at 4.685 scale, else least
// squares. The gradient is sum psi(r) J; the curvature sum w(r) J J^T (IRLS: robust start, but only
// linear convergence, ~0.2 per step, as the weights follow the residuals) or, with newton, the
// loss's exact curvature sum psi'(r) J J^T (Gauss-Newton on the M-estimator: quadratic convergence
// near the optimum, where it is positive definite). n counts the voxels inside the Tukey cut-off.
// kHessian = false: the gradient and sums only (jtj stays zero), for a chord step.
struct NormalEq {
  Mat7 jtj = Mat7::Zero();
  Vec7 jtr = Vec7::Zero();
  double n = 0.0, sum_psi2 = 0.0, sum_dpsi = 0.0;
};
// The voxels are taken in blocks of kAccumulateBlock: the per-voxel model (distance, table, Tukey
// weight) is evaluated into the block's Jacobian columns (stage 1), then the 7 gradient and 28
// curvature sums are dot products over the block (stage 2, SIMD-vectorised; the scalar loop's 28
// dependent accumulations per voxel were ~2/3 of its cost). On x86-64 CPUs with AVX2 and FMA, a
// build of the kernel for them is chosen at run time, whose stage 1 takes four voxels at a time
// (intrinsics: GCC 12 keeps that loop scalar). Its sums differ from the portable build's in the last
// bits (fused multiply-adds, and the summation order follows the vector width), as they would
// between compilers; `tests/segmentation/refine_test.cc` checks the two agree.
constexpr int kAccumulateBlock = 64;
// 1 / c^2 of the Tukey loss at c = 4.685 robust scales (95 % efficiency); 0 (least squares) for scale 0.
double TukeyInvC2(double scale) { return scale > 0 ? 1.0 / (4.685 * 4.685 * scale * scale) : 0.0; }
struct BlockColumns {
  alignas(32) double jac[7][kAccumulateBlock], wj[7][kAccumulateBlock], wr[kAccumulateBlock];
  double n = 0.0, sum_psi2 = 0.0, sum_dpsi = 0.0;
};
struct ModelAt {  // the parameters stage 1 needs
  double px, py, pz, pr, pa, pb, inv_c2, newton_w;
};
// Stage 1 for voxels [k0, m) of a block, one at a time.
[[gnu::always_inline]] inline void ColumnsScalar(const ShellVoxel* block, int k0, int m, const ModelAt& mp,
                                                 const BallTable& table, BlockColumns* bc) {
  for (int k = k0; k < m; ++k) {
    const ShellVoxel& q = block[k];
    const double dx = q.dx - mp.px, dy = q.dy - mp.py, dz = q.dz - mp.pz;
    const double u = std::sqrt(dx * dx + dy * dy + dz * dz);
    const BallValue b = table.At(u - mp.pr);
    const double r = mp.pa + mp.pb * (b.f + q.g) - q.f;
    const double t2 = r * r * mp.inv_c2;
    // Voxels beyond the Tukey cut-off get zero weights.
    const double in = t2 < 1.0 ? 1.0 : 0.0, v = t2 < 1.0 ? 1.0 - t2 : 0.0;
    const double w = v * v, dpsi = v * (1 - 5 * t2) * in;
    const double wh = w + mp.newton_w * (dpsi - w), wr = w * r;
    const double cu = -mp.pb * b.du / (u > 1e-9 ? u : 1e-9);
    bc->jac[0][k] = cu * dx, bc->jac[1][k] = cu * dy, bc->jac[2][k] = cu * dz, bc->jac[3][k] = mp.pb * b.dr;
    bc->jac[4][k] = 1.0, bc->jac[5][k] = b.f + q.g, bc->jac[6][k] = mp.pb * b.ds;
    for (int a = 0; a < 7; ++a) bc->wj[a][k] = wh * bc->jac[a][k];
    bc->wr[k] = wr;
    bc->n += in;
    bc->sum_psi2 += wr * wr;
    bc->sum_dpsi += dpsi;
  }
}
#if defined(__GNUC__) && defined(__x86_64__)
static_assert(sizeof(ShellVoxel) == 5 * sizeof(float), "ColumnsAvx2 gathers ShellVoxel fields at a stride of 5 floats");
static_assert(sizeof(BallValue) == 4 * sizeof(double), "ColumnsAvx2 loads a BallTable node as 4 doubles");
// Stage 1, four voxels at a time (the same arithmetic as ColumnsScalar), the rest one at a time.
[[gnu::target("avx2,fma")]] inline void ColumnsAvx2(const ShellVoxel* block, int m, const ModelAt& mp,
                                                   const BallTable& table, BlockColumns* bc) {
  const __m128i stride = _mm_setr_epi32(0, 5, 10, 15);  // ShellVoxel is 5 floats
  const __m256d px = _mm256_set1_pd(mp.px), py = _mm256_set1_pd(mp.py), pz = _mm256_set1_pd(mp.pz);
  const __m256d pa = _mm256_set1_pd(mp.pa), pb = _mm256_set1_pd(mp.pb), inv_c2 = _mm256_set1_pd(mp.inv_c2);
  const __m256d newton_w = _mm256_set1_pd(mp.newton_w), one = _mm256_set1_pd(1.0), zero = _mm256_setzero_pd();
  const __m256d shift = _mm256_set1_pd(mp.pr + table.t0()), inv_step = _mm256_set1_pd(1.0 / BallTable::kStep);
  const __m256d last = _mm256_set1_pd(table.last()), tiny = _mm256_set1_pd(1e-9), five = _mm256_set1_pd(5.0);
  const double* nodes = table.nodes();
  __m256d n = zero, sum_psi2 = zero, sum_dpsi = zero;
  int k = 0;
  for (; k + 4 <= m; k += 4) {
    const float* base = &block[k].dx;
    const __m256d dx = _mm256_sub_pd(_mm256_cvtps_pd(_mm_i32gather_ps(base, stride, 4)), px);
    const __m256d dy = _mm256_sub_pd(_mm256_cvtps_pd(_mm_i32gather_ps(base + 1, stride, 4)), py);
    const __m256d dz = _mm256_sub_pd(_mm256_cvtps_pd(_mm_i32gather_ps(base + 2, stride, 4)), pz);
    const __m256d qf = _mm256_cvtps_pd(_mm_i32gather_ps(base + 3, stride, 4));
    const __m256d qg = _mm256_cvtps_pd(_mm_i32gather_ps(base + 4, stride, 4));
    const __m256d u = _mm256_sqrt_pd(_mm256_fmadd_pd(dx, dx, _mm256_fmadd_pd(dy, dy, _mm256_mul_pd(dz, dz))));
    // Table lookup (BallTable::At): x = clamp((u - R - t0) / h, 0, last), node k = floor(x).
    const __m256d y = _mm256_mul_pd(_mm256_sub_pd(u, shift), inv_step);
    const __m256d x = _mm256_min_pd(_mm256_max_pd(y, zero), last);
    const __m128i node = _mm256_cvttpd_epi32(x);
    const __m256d frac = _mm256_sub_pd(x, _mm256_cvtepi32_pd(node));
    alignas(16) int idx[4];
    alignas(32) double wf[4];
    _mm_store_si128(reinterpret_cast<__m128i*>(idx), node);
    _mm256_store_pd(wf, frac);
    __m256d row[4];  // (f, du, dr, ds) of each voxel, interpolated
    for (int j = 0; j < 4; ++j) {
      const __m256d lo = _mm256_loadu_pd(nodes + 4 * idx[j]), hi = _mm256_loadu_pd(nodes + 4 * idx[j] + 4);
      row[j] = _mm256_fmadd_pd(_mm256_set1_pd(wf[j]), _mm256_sub_pd(hi, lo), lo);
    }
    // Transpose the 4 x 4 block: f, du, dr, ds across the four voxels.
    const __m256d t0 = _mm256_unpacklo_pd(row[0], row[1]), t1 = _mm256_unpackhi_pd(row[0], row[1]);
    const __m256d t2 = _mm256_unpacklo_pd(row[2], row[3]), t3 = _mm256_unpackhi_pd(row[2], row[3]);
    const __m256d bf = _mm256_permute2f128_pd(t0, t2, 0x20), bdu = _mm256_permute2f128_pd(t1, t3, 0x20);
    const __m256d bdr = _mm256_permute2f128_pd(t0, t2, 0x31), bds = _mm256_permute2f128_pd(t1, t3, 0x31);
    const __m256d fg = _mm256_add_pd(bf, qg);
    const __m256d r = _mm256_sub_pd(_mm256_fmadd_pd(pb, fg, pa), qf);
    const __m256d tt = _mm256_mul_pd(_mm256_mul_pd(r, r), inv_c2);
    const __m256d inside = _mm256_cmp_pd(tt, one, _CMP_LT_OQ);
    const __m256d in = _mm256_and_pd(inside, one), v = _mm256_and_pd(inside, _mm256_sub_pd(one, tt));
    const __m256d w = _mm256_mul_pd(v, v);
    const __m256d dpsi = _mm256_mul_pd(_mm256_mul_pd(v, _mm256_fnmadd_pd(five, tt, one)), in);
    const __m256d wh = _mm256_fmadd_pd(newton_w, _mm256_sub_pd(dpsi, w), w), wr = _mm256_mul_pd(w, r);
    const __m256d cu = _mm256_sub_pd(zero, _mm256_div_pd(_mm256_mul_pd(pb, bdu), _mm256_max_pd(u, tiny)));
    const __m256d col[7] = {_mm256_mul_pd(cu, dx), _mm256_mul_pd(cu, dy), _mm256_mul_pd(cu, dz), _mm256_mul_pd(pb, bdr),
                            one,                   fg,                    _mm256_mul_pd(pb, bds)};
    for (int a = 0; a < 7; ++a) {
      _mm256_store_pd(&bc->jac[a][k], col[a]);
      _mm256_store_pd(&bc->wj[a][k], _mm256_mul_pd(wh, col[a]));
    }
    _mm256_store_pd(&bc->wr[k], wr);
    n = _mm256_add_pd(n, in);
    sum_psi2 = _mm256_fmadd_pd(wr, wr, sum_psi2);
    sum_dpsi = _mm256_add_pd(sum_dpsi, dpsi);
  }
  alignas(32) double s[3][4];
  _mm256_store_pd(s[0], n);
  _mm256_store_pd(s[1], sum_psi2);
  _mm256_store_pd(s[2], sum_dpsi);
  bc->n += (s[0][0] + s[0][1]) + (s[0][2] + s[0][3]);
  bc->sum_psi2 += (s[1][0] + s[1][1]) + (s[1][2] + s[1][3]);
  bc->sum_dpsi += (s[2][0] + s[2][1]) + (s[2][2] + s[2][3]);
  ColumnsScalar(block, k, m, mp, table, bc);
}
#endif
template <bool kHessian, bool kAvx2>
[[gnu::always_inline]] inline NormalEq AccumulateBody(const ShellVoxel* vox, std::size_t count, const Vec7& p,
                                                     const BallTable& table, double scale, bool newton) {
  double h[28] = {}, g[7] = {};
  const ModelAt mp{p(0), p(1), p(2), p(3), p(4), p(5), TukeyInvC2(scale),
                   newton ? 1.0 : 0.0};
  BlockColumns bc;
  for (std::size_t i0 = 0; i0 < count; i0 += kAccumulateBlock) {
    const int m = static_cast<int>(std::min<std::size_t>(kAccumulateBlock, count - i0));
#if defined(__GNUC__) && defined(__x86_64__)
    if constexpr (kAvx2) ColumnsAvx2(vox + i0, m, mp, table, &bc);
    else ColumnsScalar(vox + i0, 0, m, mp, table, &bc);
#else
    ColumnsScalar(vox + i0, 0, m, mp, table, &bc);
#endif
    for (int a = 0; a < 7; ++a) {
      double s = 0.0;
#pragma omp simd reduction(+ : s)
      for (int k = 0; k < m; ++k) s += bc.wr[k] * bc.jac[a][k];
      g[a] += s;
    }
    if constexpr (kHessian) {
      int idx = 0;
      for (int a = 0; a < 7; ++a)
        for (int c = 0; c <= a; ++c, ++idx) {
          double s = 0.0;
#pragma omp simd reduction(+ : s)
          for (int k = 0; k < m; ++k) s += bc.wj[a][k] * bc.jac[c][k];
          h[idx] += s;
        }
    }
  }
  NormalEq ne;
  int k = 0;
  for (int a = 0; a < 7; ++a) {
    ne.jtr(a) = g[a];
    for (int c = 0; c <= a; ++c, ++k) ne.jtj(a, c) = ne.jtj(c, a) = h[k];
  }
  ne.n = bc.n;
  ne.sum_psi2 = bc.sum_psi2;
  ne.sum_dpsi = bc.sum_dpsi;
  return ne;
}
#if defined(__GNUC__) && defined(__x86_64__)
template <bool kHessian>
[[gnu::target("avx2,fma")]] NormalEq AccumulateAvx2(const ShellVoxel* vox, std::size_t count, const Vec7& p,
                                                    const BallTable& table, double scale, bool newton) {
  return AccumulateBody<kHessian, true>(vox, count, p, table, scale, newton);
}
#endif
std::atomic<bool> g_vector_kernel{true};
bool Avx2Available() {
#if defined(__GNUC__) && defined(__x86_64__)
  static const bool has = __builtin_cpu_supports("avx2") && __builtin_cpu_supports("fma");
  return has;
#else
  return false;
#endif
}
template <bool kHessian = true>
NormalEq Accumulate(const ShellVoxel* vox, std::size_t count, const Vec7& p, const BallTable& table, double scale,
                    bool newton) {
#if defined(__GNUC__) && defined(__x86_64__)
  if (g_vector_kernel.load(std::memory_order_relaxed) && Avx2Available())
    return AccumulateAvx2<kHessian>(vox, count, p, table, scale, newton);
#endif
  return AccumulateBody<kHessian, false>(vox, count, p, table, scale, newton);
}
template <bool kHessian = true>
NormalEq Accumulate(const std::vector<ShellVoxel>& vox, const Vec7& p, const BallTable& table, double scale,
                    bool newton) {
  return Accumulate<kHessian>(vox.data(), vox.size(), p, table, scale, newton);
}

// ---- Modelled marker holes (hole_model.h) ----
// The grey model with holes is A + B (ball + g - sum_h m_h); each hole adds 4 parameters to the
// fit's 7: its direction (two small rotations of its frame), half-width a and depth L, fitted
// jointly with the sphere (a masked hole takes its cap of the shell out of the fit: on the R 8
// lattice at blur 1.5, SNR 10, 0.042 voxel without holes, 0.073 with two masked).
// The start box (kHoleStartHalfWidth, kHoleStartDepth) and the bounds are hole_model.h's. A box
// that ends at the upper bound models something else (a neck's rim, an artefact): the fit is then
// redone with the deficits masked.
constexpr double kHoleNearMargin = 1.5;  // voxels beyond a hole's reach still evaluated with it
constexpr double kHoleMinSize = 0.25;
Vec3 FromCentre(const ShellVoxel& q, const Vec7& p) { return Vec3(q.dx - p(0), q.dy - p(1), q.dz - p(2)); }
bool NearAnyHole(const Vec3& e, const Vec7& p, const std::vector<MarkerHole>& holes) {
  for (const MarkerHole& h : holes)
    if (h.Near(e, p(3), p(6), kHoleNearMargin)) return true;
  return false;
}
// Moves the voxels that may see a hole to the end of *vox; returns how many others lead.
std::size_t PartitionNearHoles(std::vector<ShellVoxel>* vox, const Vec7& p, const std::vector<MarkerHole>& holes) {
  const auto far_end = std::stable_partition(vox->begin(), vox->end(), [&](const ShellVoxel& q) {
    return !NearAnyHole(FromCentre(q, p), p, holes);
  });
  return static_cast<std::size_t>(far_end - vox->begin());
}
double HoleDeficit(const Vec3& e, const Vec7& p, const std::vector<MarkerHole>& holes) {
  double m = 0.0;
  for (const MarkerHole& h : holes) m += EvaluateHole(h, e, p(3), p(6), Gauss()).m;
  return m;
}
struct JointEq {
  Eigen::MatrixXd jtj;
  Eigen::VectorXd jtr;
  double n = 0.0, sum_psi2 = 0.0, sum_dpsi = 0.0;
};
// Normal equations of the model with holes over vox: [0, n_far) with the 7-parameter kernel (no
// hole reaches them), [n_far, size) with the dense one.
JointEq AccumulateJoint(const std::vector<ShellVoxel>& vox, std::size_t n_far, const Vec7& p,
                        const std::vector<MarkerHole>& holes, const BallTable& table, double scale, bool newton) {
  const int k_all = 7 + 4 * static_cast<int>(holes.size());
  JointEq je;
  je.jtj.setZero(k_all, k_all);
  je.jtr.setZero(k_all);
  const NormalEq far = Accumulate(vox.data(), n_far, p, table, scale, newton);
  je.jtj.topLeftCorner<7, 7>() = far.jtj;
  je.jtr.head<7>() = far.jtr;
  je.n = far.n, je.sum_psi2 = far.sum_psi2, je.sum_dpsi = far.sum_dpsi;
  const double inv_c2 = TukeyInvC2(scale);
  const double pb = p(5);
  Eigen::VectorXd j(k_all);
  Eigen::MatrixXd h_near = Eigen::MatrixXd::Zero(k_all, k_all);
  for (std::size_t i = n_far; i < vox.size(); ++i) {
    const ShellVoxel& q = vox[i];
    const Vec3 e = FromCentre(q, p);
    const double u = e.norm();
    const BallValue b = table.At(u - p(3));
    double m = 0.0;
    Vec3 dm_de = Vec3::Zero();
    double dm_dr = 0.0;
    for (std::size_t k = 0; k < holes.size(); ++k) {
      const MarkerHole& h = holes[k];
      const HoleValue hv = EvaluateHole(h, e, p(3), p(6), Gauss());
      m += hv.m;
      dm_de += hv.ds * h.d + hv.dx * h.t1 + hv.dy * h.t2;
      dm_dr -= hv.ds;
      const double s = e.dot(h.d), x = e.dot(h.t1), y = e.dot(h.t2);
      j(7 + 4 * k) = -pb * (hv.ds * x - hv.dx * s);
      j(8 + 4 * k) = -pb * (hv.ds * y - hv.dy * s);
      j(9 + 4 * k) = -pb * hv.da;
      j(10 + 4 * k) = -pb * hv.dl;
    }
    const double r = p(4) + pb * (b.f + q.g - m) - q.f;
    const double t2 = r * r * inv_c2;
    if (t2 >= 1.0) continue;
    const double w = (1 - t2) * (1 - t2), dpsi = (1 - t2) * (1 - 5 * t2);
    const double wh = newton ? dpsi : w, wr = w * r;
    const double cu = -pb * b.du / std::max(u, 1e-9);
    j.head<3>() = cu * e + pb * dm_de;
    j(3) = pb * (b.dr - dm_dr);
    j(4) = 1.0;
    j(5) = b.f + q.g - m;
    j(6) = pb * b.ds;
    h_near.selfadjointView<Eigen::Lower>().rankUpdate(j, wh);
    je.jtr += wr * j;
    je.n += 1.0;
    je.sum_psi2 += wr * wr;
    je.sum_dpsi += dpsi;
  }
  je.jtj += h_near.selfadjointView<Eigen::Lower>();
  return je;
}
// Robust residual scale (1.4826 MAD about 0) of the voxels, of the model with `holes` (may be empty).
double ResidualScale(const std::vector<ShellVoxel>& vox, const Vec7& p, const BallTable& table,
                     const std::vector<MarkerHole>& holes, std::vector<double>& buf) {
  buf.clear();
  for (const ShellVoxel& q : vox) {
    const Vec3 e = FromCentre(q, p);
    const double m = !holes.empty() && NearAnyHole(e, p, holes) ? HoleDeficit(e, p, holes) : 0.0;
    buf.push_back(std::abs(p(4) + p(5) * (table.At(e.norm() - p(3)).f + q.g - m) - q.f));
  }
  // Floored at 1 % of the contrast B, the blurred-ball model's own accuracy (as in MaskAnomalies):
  // on noise-free or very clean data the MAD of the residuals is ~2e-4 of the contrast, the Tukey
  // cut-off then lies below the model's error, voxels flip in and out of it with every 0.01 voxel
  // of motion, and a Newton step on that rugged loss jumped 0.7 voxel to a fit with a tenth of the
  // shell as inliers (the noise-free render of the bundled sample, scan 3).
  return std::max({1e-4, 0.01 * std::abs(p(5)), 1.4826 * Median(buf)});
}

// VoxelFit's `sensitivity`: one pass over the final voxels at the final p (the Tukey M-estimator at
// `scale`, curvature h from the fit's last normal equations): per neighbour, C_k = sum psi' J (B
// dg_k/d(c_k, R_k))^T over the voxels its blurred ball reaches (g > 0: a few tenths of the shell);
// d(c, R)/d(c_k, R_k) = -(h^-1 C_k) rows 0-3.
void NeighbourSensitivities(const std::vector<ShellVoxel>& vox, const Vec7& p, const BallTable& table, double scale,
                            const Mat7& h, const Vec3& origin, const std::vector<Neighbour>& nb,
                            const std::vector<NeighbourBall>& balls, std::vector<NeighbourSensitivity>* out) {
  using Mat74 = Eigen::Matrix<double, 7, 4>;
  const Eigen::LDLT<Mat7> ldlt(h);
  if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().array() > 0).all()) return;
  const double inv_c2 = TukeyInvC2(scale);
  const std::size_t m = nb.size();
  std::vector<double> lo2(m), hi2(m);
  for (std::size_t k = 0; k < m; ++k) {
    const double reach = balls[nb[k].index].reach();
    lo2[k] = std::pow(std::max(0.0, nb[k].radius - reach), 2);
    hi2[k] = std::pow(nb[k].radius + reach, 2);
  }
  std::vector<Mat74> c(m, Mat74::Zero());
  for (const ShellVoxel& q : vox) {
    if (!(q.g > 0.0f)) continue;  // no neighbour's ball here
    const double dx = q.dx - p(0), dy = q.dy - p(1), dz = q.dz - p(2);
    const double u = std::sqrt(dx * dx + dy * dy + dz * dz);
    const BallValue b = table.At(u - p(3));
    const double r = p(4) + p(5) * (b.f + q.g) - q.f;
    const double t2 = r * r * inv_c2;
    if (t2 >= 1.0) continue;
    const double w = inv_c2 > 0 ? (1 - t2) * (1 - 5 * t2) : 1.0;
    const double cu = -p(5) * b.du / std::max(u, 1e-9);
    Vec7 j;
    j << cu * dx, cu * dy, cu * dz, p(5) * b.dr, 1.0, b.f + q.g, p(5) * b.ds;
    j *= w;
    const Vec3 qa = origin + Vec3(q.dx, q.dy, q.dz);
    for (std::size_t k = 0; k < m; ++k) {
      const Vec3 e = qa - nb[k].centre;
      const double e2 = e.squaredNorm();
      if (e2 <= lo2[k] || e2 >= hi2[k]) continue;
      const double uk = std::sqrt(e2);
      const double slope = balls[nb[k].index].Slope(uk - nb[k].radius);
      if (slope == 0.0) continue;
      Vec4 dg;  // B dg_k / d(c_k, R_k)
      dg.head<3>() = -p(5) * slope / std::max(uk, 1e-9) * e;
      dg(3) = -p(5) * slope;
      c[k].noalias() += j * dg.transpose();
    }
  }
  for (std::size_t k = 0; k < m; ++k) {
    const Mat74 sol = ldlt.solve(c[k]);
    if (!sol.allFinite()) continue;
    const Eigen::Matrix4d a = -sol.topRows<4>();
    NeighbourSensitivity ns;
    ns.index = nb[k].index;
    ns.cc = static_cast<float>(a.topLeftCorner<3, 3>().squaredNorm());
    ns.cr = static_cast<float>(a.block<3, 1>(0, 3).squaredNorm());
    ns.rc = static_cast<float>(a.block<1, 3>(3, 0).squaredNorm());
    ns.rr = static_cast<float>(a(3, 3) * a(3, 3));
    if (ns.cc + ns.cr + ns.rc + ns.rr > 0.0f) out->push_back(ns);
  }
}

}  // namespace

bool UseVectorKernel(bool enable) {
  g_vector_kernel.store(enable);
  return Avx2Available();
}

NeighbourBall::NeighbourBall(double r, double s) : reach_(4.0 * s + 0.5), t0_(-reach_) {
  const int n = static_cast<int>(std::ceil(2.0 * reach_ / kStep)) + 2;
  f_.resize(static_cast<std::size_t>(n));
  for (int k = 0; k < n; ++k) f_[k] = static_cast<float>(BlurredBall(std::max(0.0, r + t0_ + k * kStep), r, s).f);
}

// Final sub-voxel fit of the blurred-ball model A + B (ball(|q - c|; R, sigma) + g) to the voxels of
// the sphere's shell (|q - c| - R within 3 sigma + 1), Gauss-Newton with Tukey weights; g is the
// neighbours' blurred balls (their spheres from the profile fit, fixed), so the voxels next to a
// neighbour are modelled rather than masked: in a random packing with 6-10 contacts a mask of
// R_k + 3 sigma + 1 about every neighbour left too little of the shell. Lenses, neck fillets and
// marker holes, which the model lacks, are found from the residuals after a first fit on a subset
// and removed (MaskAnomalies), then the fit is finished on the rest.
// Uses every voxel of the edge, not one sample per profile: the noise-limited error shrinks to
// about the Cramer-Rao bound of the shell, and the model has no curvature bias.
// Cost: the profile (R, sigma) go into a tabulated radial profile per iteration (BallTable, no
// exp/erf per voxel); the IRLS iterations from the profile fit's start run on a regular subset of
// ~kSubset voxels (7 parameters; the start is within a few 0.1 voxel); then, on the whole shell, one
// Newton step of the Tukey M-estimator at a fixed scale and chord steps until the centre/radius
// update (or the next one predicted) is below 1e-4 voxel: typically 1.5 passes over the shell.
namespace {

template <typename T>
bool FitShell(const Volume<T>& v, const Sampler<T>& smp, const std::vector<Neighbour>& nb,
              const std::vector<NeighbourBall>& balls, double sigma, bool model, int expected_holes, bool model_holes, Vec3* centre,
              double* radius, double* centre_sigma, double* radius_sigma, std::vector<FoundHole>* holes_out,
              double reach, int max_shells, double* pore_out, double* solid_out,
              std::vector<NeighbourSensitivity>* sensitivity) {
  if (holes_out) holes_out->clear();
  if (sensitivity) sensitivity->clear();
  constexpr std::size_t kSubset = 2500;
  constexpr int kSubsetIterations = 12, kFullIterations = 4, kMaskedIterations = 3;
  Vec7 p;
  p << 0.0, 0.0, 0.0, *radius, 0.0, 1.0, std::max(0.3, sigma);
  const double band = 3.0 * p(6) + 1.0;
  // Neck zones are sought up to s_max: the fillet of a neck a/R = 0.6 between spheres of radius R
  // lies within s < 0.4 R (0.25 R at a/R = 0.5), its blurred halo within 3 sigma + 1 more.
  double r_min = *radius;
  for (const Neighbour& n : nb) r_min = std::min(r_min, n.radius);
  const double s_lo = -2.0 * band - 2.0, s_max = 0.4 * r_min + band;
  std::vector<const NeighbourBall*> nb_balls(nb.size());
  for (std::size_t k = 0; k < nb.size(); ++k) nb_balls[k] = &balls[nb[k].index];
  std::vector<std::int16_t> zone_of;
  std::vector<float> zone_s;
  // The shell is collected about `origin` and `r_shell` (the start; moved when the fit drifts).
  Vec3 origin = *centre;
  double r_shell = *radius;
  std::vector<ShellVoxel> vox;
  // The regular subset vox[0], vox[k], vox[2k], ... (k = size / kSubset), copied contiguously: strided
  // reads of a 1 MB shell missed the cache on every voxel and cost more than the full-shell passes.
  std::vector<ShellVoxel> subset;
  auto take_subset = [&] {
    const std::size_t k = std::max<std::size_t>(1, vox.size() / kSubset);
    subset.clear();
    for (std::size_t i = 0; i < vox.size(); i += k) subset.push_back(vox[i]);
  };
  // Table range: the shell's t range plus the moves the acceptance test below allows.
  const double t_lo = -band - 2.5, t_hi = band + 2.5;
  BallTable table;
  std::vector<double> buf;
  std::vector<MarkerHole> holes;  // modelled marker holes (model_holes; found after the subset fit)
  // Step from the normal equations; < 0 when they are singular or not positive definite.
  auto step = [&](const NormalEq& ne) {
    const Eigen::LDLT<Mat7> ldlt(ne.jtj);
    if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().array() > 0).all()) return -1.0;
    const Vec7 d = ldlt.solve(-ne.jtr);
    if (!d.allFinite()) return -1.0;
    p += d;
    p(6) = std::clamp(p(6), 0.2, 5.0);
    return d.head<4>().norm();
  };
  // IRLS on the subset (least squares for two steps, then Tukey). A fit that leaves the shell's
  // reach (2 voxels from its origin) is, with modelled neighbours, followed with a shell collected
  // about where it went, up to max_shells shells and `reach` R (at least 2 voxels) from the start: a
  // profile fit from a handful of profiles (a sphere with 6-10 necks, a marker hole facing one of
  // them) can start 2-3 voxels off, and the profile fit, 2 voxels off, stood where this fit stopped.
  // The distance maximum of a small sphere with fat necks to larger ones, or of one cut by a face,
  // lies up to ~0.4 R off its centre: with 0.3 R an independent dense phantom (numpy/scipy, SNR 5)
  // kept two such spheres as their flagged profile fits 1.9 and 2.8 voxels off and lost 15 of 117
  // spheres cut by the faces; with 0.5 R none is off by more than 0.31 and 5 are lost. (A fit that
  // walks into a neighbour converges on it and is removed as its duplicate below the fit.)
  // Without the model the start is a profile fit from most of the sphere's directions.
  const double max_total = std::max(2.0, reach * *radius);
  for (int shell = 0;; ++shell) {
    vox = CollectShell(v, smp, nb, nb_balls, origin, r_shell, band, s_max, model, &zone_of, &zone_s);
    if (vox.size() < 200) return false;
    take_subset();
    bool drifted = false;
    for (int it = 0; it < kSubsetIterations; ++it) {
      table.Build(p(3), p(6), t_lo, t_hi);
      const double scale = it < 2 ? 0.0 : ResidualScale(subset, p, table, holes, buf);
      const double moved = step(Accumulate(subset, p, table, scale, false));
      if (moved < 0) return false;
      if (std::abs(p(3) - r_shell) > 2.0 || p.head<3>().norm() > 2.0) {
        drifted = true;
        break;
      }
      if (moved < 1e-3 && it >= 3) break;
    }
    if (!drifted) break;
    if (!model || shell + 1 >= max_shells) return false;
    origin += p.head<3>();
    r_shell = p(3);
    p.head<3>().setZero();
    if ((origin - *centre).norm() > max_total || std::abs(r_shell - *radius) > max_total || !(r_shell > 1.0))
      return false;
  }
  table.Build(p(3), p(6), t_lo, t_hi);
  // Anomalies from the residuals of the subset fit, then refit; repeated once from the whole shell
  // with the refined parameters where the refit moved the centre or radius by more than 0.1 voxel
  // (a start off by a few 0.1 voxel shows as spurious zones and patches). With model_holes the
  // expected holes MaskAnomalies finds are modelled (jointly fitted) instead of removed.
  const std::vector<ShellVoxel> all = model ? std::move(vox) : std::vector<ShellVoxel>();
  if (model) vox = all;
  JointEq je;  // the last normal equations of the fit with holes
  // Step from the normal equations with holes; < 0 as `step`. The holes' parameters are damped by
  // 1e-3 of their curvature (a noise cell taken for a hole gives its box almost no constraint) and
  // kept in bounds: the frame turns by at most 0.2 rad a step, a in [0.25, R/2], L in [0.25, R].
  auto joint_step = [&](const JointEq& eq) {
    Eigen::MatrixXd a = eq.jtj;
    const double floor = 1e-12 * a.diagonal().head<7>().cwiseAbs().sum();
    for (Eigen::Index k = 7; k < a.rows(); ++k) a(k, k) += 1e-3 * std::abs(a(k, k)) + floor;
    const Eigen::LDLT<Eigen::MatrixXd> ldlt(a);
    if (ldlt.info() != Eigen::Success || !(ldlt.vectorD().array() > 0).all()) return -1.0;
    const Eigen::VectorXd d = ldlt.solve(-eq.jtr);
    if (!d.allFinite()) return -1.0;
    p += d.head<7>();
    p(6) = std::clamp(p(6), 0.2, 5.0);
    for (std::size_t k = 0; k < holes.size(); ++k) {
      MarkerHole& h = holes[k];
      RotateHole(&h, std::clamp(d(7 + 4 * k), -0.2, 0.2), std::clamp(d(8 + 4 * k), -0.2, 0.2));
      h.a = std::clamp(h.a + d(9 + 4 * k), kHoleMinSize, MaxHoleHalfWidth(p(3)));
      h.depth = std::clamp(h.depth + d(10 + 4 * k), kHoleMinSize, MaxHoleDepth(p(3)));
    }
    return d.head<4>().norm();
  };
  // One step of the fit with holes over `set` (re-partitioned about the holes first).
  auto hole_step = [&](std::vector<ShellVoxel>& set, double scale, bool newton) {
    const std::size_t n_far = PartitionNearHoles(&set, p, holes);
    je = AccumulateJoint(set, n_far, p, holes, table, scale, newton);
    double moved = joint_step(je);
    if (moved < 0 && newton) {
      je = AccumulateJoint(set, n_far, p, holes, table, scale, false);
      moved = joint_step(je);
    }
    return moved;
  };
  std::vector<FoundHole> reported;  // the last anomaly search's holes (masking)
  for (int round = 0; round < (model ? 2 : 0); ++round) {
    table.Build(p(3), p(6), t_lo, t_hi);
    std::vector<float> deficit;
    std::vector<Vec3> modelled, found;
    if (!holes.empty()) {
      deficit.resize(all.size());
      for (std::size_t i = 0; i < all.size(); ++i) {
        const Vec3 e = FromCentre(all[i], p);
        deficit[i] = static_cast<float>(NearAnyHole(e, p, holes) ? HoleDeficit(e, p, holes) : 0.0);
      }
      for (const MarkerHole& h : holes) modelled.push_back(h.d);
    }
    const std::vector<char> drop =
        MaskAnomalies(all, zone_of, zone_s, static_cast<int>(nb.size()), p, table, p(6), s_lo, s_max, expected_holes,
                      buf, holes.empty() ? nullptr : &deficit, modelled, model_holes ? &found : nullptr,
                      model_holes || !holes_out ? nullptr : &reported);
    for (const Vec3& d : found) holes.push_back(HoleAlong(d, kHoleStartHalfWidth, kHoleStartDepth));
    vox.clear();
    for (std::size_t i = 0; i < all.size(); ++i)
      if (!drop[i]) vox.push_back(all[i]);
    if (vox.size() < 200) return false;
    if (vox.size() == all.size() && found.empty()) break;
    take_subset();
    const Vec4 start = p.head<4>();
    const double scale = ResidualScale(subset, p, table, holes, buf);
    // New holes start from a nominal box: a few more iterations for their size.
    const int iterations = found.empty() ? kMaskedIterations : kMaskedIterations + 3;
    for (int it = 0; it < iterations; ++it) {
      if (it > 0) table.Build(p(3), p(6), t_lo, t_hi);
      const double moved = holes.empty() ? step(Accumulate(subset, p, table, scale, false)) : hole_step(subset, scale, false);
      if (moved < 0 || std::abs(p(3) - r_shell) > 2.0 || p.head<3>().norm() > 2.0) return false;
      if (moved < 1e-2 && (found.empty() || it >= 3)) break;
    }
    // Again from the whole shell where the refit moved; or, with holes modelled, where fewer than
    // the expected were found: with one modelled, the second stands out of the residuals better.
    const bool seek_holes = model_holes && !found.empty() && static_cast<int>(holes.size()) < expected_holes;
    if ((p.head<4>() - start).norm() < 0.1 && !seek_holes) break;
  }
  // Newton steps on the whole shell with the scale fixed (one objective, quadratic convergence: two
  // passes from the subset's optimum); an IRLS step where the Tukey curvature is not positive definite.
  table.Build(p(3), p(6), t_lo, t_hi);
  const double scale = ResidualScale(subset, p, table, holes, buf);
  NormalEq ne;
  double prev = 0.0;
  for (int it = 0; it < kFullIterations; ++it) {
    if (it > 0) table.Build(p(3), p(6), t_lo, t_hi);
    double moved = -1.0;
    if (!holes.empty()) {
      moved = hole_step(vox, scale, true);  // (no chord step: the holes' parameters move more)
    } else if (it == 1) {
      // Chord step: the new gradient with the last curvature, which has barely changed after a
      // step of a few 0.01 voxel (about half the cost of a Newton pass, error ~ product of steps).
      const NormalEq g = Accumulate<false>(vox, p, table, scale, true);
      ne.jtr = g.jtr;
      ne.n = g.n, ne.sum_psi2 = g.sum_psi2, ne.sum_dpsi = g.sum_dpsi;
      moved = step(ne);
    } else {
      ne = Accumulate(vox, p, table, scale, true);
      moved = step(ne);
      if (moved < 0) {
        ne = Accumulate(vox, p, table, scale, false);
        moved = step(ne);
      }
    }
    if (moved < 0) return false;
    // Done when this step, or the next one predicted from (super-)linear convergence
    // (e_k+1 <= e_k^2 / e_k-1), is below 1e-4 voxel.
    if (moved < 1e-4 || (it > 0 && moved * moved < 1e-4 * prev)) break;
    prev = moved;
  }
  for (const MarkerHole& h : holes)
    if (h.a >= MaxHoleHalfWidth(p(3)) || h.depth >= MaxHoleDepth(p(3)))
      return FitShell(v, smp, nb, balls, sigma, model, expected_holes, false, centre, radius, centre_sigma, radius_sigma,
                      holes_out, reach, max_shells, pore_out, solid_out, sensitivity);
  const double n_in = holes.empty() ? ne.n : je.n;
  const int k_all = 7 + 4 * static_cast<int>(holes.size());
  // Accepted moves: 1 voxel from a profile fit, 2 with modelled neighbours (starts from too few profiles).
  // (from the last shell's origin; with the model also at most max_total from the start).
  const double accept = model ? 2.0 : 1.0;
  if (!p.allFinite() || p.head<3>().norm() > accept || std::abs(p(3) - r_shell) > accept || p(5) < 0.5 || n_in <= k_all)
    return false;  // the profile fit stands where the voxel model does not converge nearby
  if ((origin + p.head<3>() - *centre).norm() > (model ? max_total : accept) ||
      std::abs(p(3) - *radius) > (model ? max_total : accept))
    return false;
  // M-estimator covariance (Huber 1981): s^2 H^-1 with s^2 = n sum psi^2 / ((n - k) sum psi'); with
  // holes the sphere's block of the joint inverse (the holes' parameters marginalised).
  Eigen::Matrix4d cov;
  if (holes.empty()) {
    const double s2 = ne.n * ne.sum_psi2 / ((ne.n - 7.0) * std::max(1e-12, ne.sum_dpsi));
    cov = (s2 * ne.jtj.inverse()).topLeftCorner<4, 4>();
  } else {
    const double s2 = je.n * je.sum_psi2 / ((je.n - k_all) * std::max(1e-12, je.sum_dpsi));
    Eigen::MatrixXd a = je.jtj;
    const double floor = 1e-12 * a.diagonal().head<7>().cwiseAbs().sum();
    for (Eigen::Index k = 7; k < a.rows(); ++k) a(k, k) += 1e-3 * std::abs(a(k, k)) + floor;
    cov = (s2 * a.ldlt().solve(Eigen::MatrixXd::Identity(k_all, k_all))).topLeftCorner<4, 4>();
  }
  if (sensitivity) {
    sensitivity->clear();
    if (model && holes.empty() && !nb.empty())
      NeighbourSensitivities(vox, p, table, scale, ne.jtj, origin, nb, balls, sensitivity);
  }
  *centre = origin + p.head<3>();
  *radius = p(3);
  *centre_sigma = std::sqrt(std::max(0.0, (cov(0, 0) + cov(1, 1) + cov(2, 2)) / 3.0));
  *radius_sigma = std::sqrt(std::max(0.0, cov(3, 3)));
  if (pore_out) *pore_out = p(4);
  if (solid_out) *solid_out = p(4) + p(5);
  if (holes_out) {
    if (holes.empty()) {
      *holes_out = std::move(reported);
    } else {
      for (const MarkerHole& h : holes)
        if (static_cast<int>(holes_out->size()) < expected_holes)
          holes_out->push_back({h.d, h.a, h.depth, std::numeric_limits<double>::quiet_NaN()});
    }
  }
  return true;
}

}  // namespace

template <typename T>
bool VoxelFit(const Volume<T>& v, const Sampler<T>& smp, const std::vector<Neighbour>& nb,
              const std::vector<NeighbourBall>& balls, const VoxelFitSettings& settings, const Vec3& centre,
              double radius, VoxelFitResult* out) {
  out->centre = centre;
  out->radius = radius;
  return FitShell(v, smp, nb, balls, settings.sigma, settings.model, settings.expected_holes, settings.model_holes,
                  &out->centre, &out->radius, &out->centre_sigma, &out->radius_sigma,
                  settings.report_holes ? &out->holes : nullptr, settings.reach, settings.max_shells, &out->pore,
                  &out->solid, &out->sensitivity);
}

template bool VoxelFit(const Volume<std::uint8_t>&, const Sampler<std::uint8_t>&, const std::vector<Neighbour>&,
                       const std::vector<NeighbourBall>&, const VoxelFitSettings&, const Vec3&, double, VoxelFitResult*);
template bool VoxelFit(const Volume<std::uint16_t>&, const Sampler<std::uint16_t>&, const std::vector<Neighbour>&,
                       const std::vector<NeighbourBall>&, const VoxelFitSettings&, const Vec3&, double, VoxelFitResult*);
template bool VoxelFit(const Volume<float>&, const Sampler<float>&, const std::vector<Neighbour>&,
                       const std::vector<NeighbourBall>&, const VoxelFitSettings&, const Vec3&, double, VoxelFitResult*);

}  // namespace tomosinter::refine_detail
