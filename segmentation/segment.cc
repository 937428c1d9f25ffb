#include "segmentation/segment.h"

#include <omp.h>

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <sstream>
#include <ctime>
#include <limits>
#include <type_traits>
#include <utility>

#include "core/measure.h"
#include "segmentation/candidates.h"
#include "segmentation/necks.h"
#include "segmentation/refine.h"
#include "segmentation/sampler.h"

namespace tomosinter {

std::string SegmentationSummary::BriefReport() const {
  std::ostringstream os;
  os << "segmentation: " << termination << ", " << num_voxels << " voxels, " << num_particles << " particles ("
     << num_candidates << " candidates, " << num_rejected << " rejected, "
     << (num_from_solid > 0 ? std::to_string(num_from_solid) + " from unexplained solid, " : "")
     << (num_outliers_refitted > 0 ? std::to_string(num_outliers_refitted) + " outlier fits refitted, " : "")
     << num_poor_fit << " poor fit, "
     << num_touching_border << " at the border), " << num_contacts << " necks, " << num_ambiguous
     << " ambiguous pairs, " << num_markers << " marker holes\n";
  if (std::isfinite(neck_fillet_share) && neck_fillet_share > 0.0 && neck_fillet_share < 1.0)
    os << "necks: shape auto, share read as fillets " << neck_fillet_share << " (the rest as plain lenses)\n";
  os << "grey levels: pore " << grey.pore << ", solid " << grey.solid << " (histogram " << grey_histogram.method
     << ": " << grey_histogram.pore << ", " << grey_histogram.solid << "); edge sigma " << edge_sigma_vox
     << " vox" << (edge_sigma_estimated ? " (estimated)" : " (given)") << "; data sigma " << data_sigma_vox
     << " vox (contacts)\n";
  os << "polarity: solid " << polarity << " (" << polarity_source;
  if (polarity_source == "auto")
    os << ": phase coverage by distance-maximum balls bright " << polarity_coverage_bright << ", dark " << polarity_coverage_dark;
  os << ")\n";
  os << "slabs: " << slabs << " x " << slab_slices << " slices (halo " << halo_slices << "), peak working "
     << peak_working_bytes / (1 << 20) << " MiB\n";
  os << "timings:";
  for (const auto& [k, t] : timings_s) os << " " << k << " " << t << " s;";
  os << "\ncpu:";
  for (const auto& [k, t] : cpu_s) os << " " << k << " " << t << " s;";
  os << "\n";
  for (const auto& w : warnings) os << "warning: " << w << "\n";
  return os.str();
}

namespace {

using Clock = std::chrono::steady_clock;
double Seconds(Clock::time_point a) { return std::chrono::duration<double>(Clock::now() - a).count(); }

// CPU seconds of the process (all threads).
double CpuSeconds() {
  timespec ts{};
  clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &ts);
  return static_cast<double>(ts.tv_sec) + 1e-9 * static_cast<double>(ts.tv_nsec);
}

// Wall and CPU time of one step, recorded into the summary.
struct StageTimer {
  Clock::time_point wall = Clock::now();
  double cpu = CpuSeconds();
  void Stop(SegmentationSummary& s, const std::string& step) const {
    s.timings_s[step] = Seconds(wall);
    s.cpu_s[step] = CpuSeconds() - cpu;
  }
};

// Restores the OpenMP thread count on scope exit.
class ThreadScope {
 public:
  explicit ThreadScope(int n) : saved_(omp_get_max_threads()) {
    if (n > 0) omp_set_num_threads(n);
  }
  ~ThreadScope() { omp_set_num_threads(saved_); }

 private:
  int saved_;
};

// Mean of values within +-4 robust sigmas of their median (symmetric trim: unbiased for symmetric
// noise, robust to marker holes, necks and walls), the window narrowed where needed so as not to
// reach `bound` (NaN: no bound; a sample cut at a threshold keeps its window on its own side, no
// truncation bias). NaN when empty.
double TrimmedMean(std::vector<float>& v, double bound = std::nan("")) {
  if (v.empty()) return std::nan("");
  const auto mid = v.begin() + static_cast<std::ptrdiff_t>(v.size() / 2);
  std::nth_element(v.begin(), mid, v.end());
  const double med = *mid;
  std::vector<float> dev(v.size());
  for (std::size_t i = 0; i < v.size(); ++i) dev[i] = static_cast<float>(std::abs(v[i] - med));
  const auto dmid = dev.begin() + static_cast<std::ptrdiff_t>(dev.size() / 2);
  std::nth_element(dev.begin(), dmid, dev.end());
  double lim = 4.0 * 1.4826 * std::max(static_cast<double>(*dmid), 1e-12);
  if (!std::isnan(bound)) lim = std::min(lim, std::abs(bound - med));
  double sum = 0.0;
  std::int64_t n = 0;
  for (float x : v)
    if (std::abs(x - med) <= lim) sum += x, ++n;
  return n > 0 ? sum / n : med;
}

// Pure-phase levels from voxels deep inside the fitted spheres and far from all of them. Voxels of
// value `mask` (a field-of-view mask, CheckTypeLimits; NaN: none) are left out.
template <typename T>
GreyLevels LevelsFromSpheres(const Volume<T>& v, const std::vector<SphereVox>& s, double sigma, double mask,
                             const GreyLevels& start, std::vector<std::string>* warnings) {
  GreyLevels g = start;
  const double margin = 3.0 * sigma + 1.5;
  std::vector<float> solid;
  std::int64_t core_voxels = 0;
  for (const auto& p : s) {
    const double rc = std::min(p.radius_vox - margin, 0.6 * p.radius_vox);
    if (rc > 0) core_voxels += static_cast<std::int64_t>(4.2 * rc * rc * rc);
  }
  const std::int64_t stride = std::max<std::int64_t>(1, static_cast<std::int64_t>(std::cbrt(core_voxels / 4e6)) + 1);
  for (const auto& p : s) {
    const double rc = std::min(p.radius_vox - margin, 0.6 * p.radius_vox);
    if (rc < 1.0) continue;
    const Vec3 lo = (p.centre_vox.array() - rc).ceil().matrix(), hi = (p.centre_vox.array() + rc).floor().matrix();
    for (std::int64_t z = std::max<std::int64_t>(0, lo.z()); z <= std::min<std::int64_t>(v.nz() - 1, hi.z()); z += stride)
      for (std::int64_t y = std::max<std::int64_t>(0, lo.y()); y <= std::min<std::int64_t>(v.ny() - 1, hi.y()); y += stride)
        for (std::int64_t x = std::max<std::int64_t>(0, lo.x()); x <= std::min<std::int64_t>(v.nx() - 1, hi.x()); x += stride)
          if ((Vec3(x, y, z) - p.centre_vox).squaredNorm() <= rc * rc && static_cast<double>(v(x, y, z)) != mask)
            solid.push_back(static_cast<float>(v(x, y, z)));
  }
  if (solid.size() >= 200) g.solid = TrimmedMean(solid);
  // Pore: voxels (on a grid capped at ~4e6 samples) more than `margin` outside every sphere.
  double rmax = 0.0;
  for (const auto& p : s) rmax = std::max(rmax, p.radius_vox);
  const double cell = std::max(4.0, rmax + margin);
  const std::int64_t gx = static_cast<std::int64_t>(std::ceil(v.nx() / cell)) + 1,
                     gy = static_cast<std::int64_t>(std::ceil(v.ny() / cell)) + 1,
                     gz = static_cast<std::int64_t>(std::ceil(v.nz() / cell)) + 1;
  std::vector<std::vector<std::int32_t>> grid(gx * gy * gz);
  for (std::size_t k = 0; k < s.size(); ++k) {
    const Eigen::Array3i c = (s[k].centre_vox / cell).array().floor().cast<int>().max(0);
    grid[std::min<std::int64_t>(c(0), gx - 1) + gx * (std::min<std::int64_t>(c(1), gy - 1) + gy * std::min<std::int64_t>(c(2), gz - 1))]
        .push_back(static_cast<std::int32_t>(k));
  }
  const std::int64_t pstride = std::max<std::int64_t>(1, static_cast<std::int64_t>(std::cbrt(v.size() / 4e6)) + 1);
  // Far from every fitted sphere is not only pore: solid that no sphere explains (particles cut by
  // the faces and not fitted, fragments, a container wall) lies there too, and in a dense packing,
  // where little pore is far from all spheres, it can be most of the sample (a 128^3 packing at
  // density 0.6 with a third of its particles cut by the faces, an independent phantom: the plain
  // trimmed mean read the pore at half the contrast, and the grey density 0.22 for 0.60). So a
  // voxel is taken only on the pore's side of the histogram's threshold and where no probe around
  // it, at `margin` / 2 and `margin` in 26 directions (each probe the mean of a 2 x 2 x 2 block,
  // against single-voxel noise), lies on the solid's side: the blurred edge of unexplained solid is
  // left out with the solid (on that phantom it read the pore 4.5 % of the contrast high). The
  // probes do not read the voxel itself, so the test does not bias its noise.
  const double thr = start.threshold;
  const bool pore_low = start.pore <= start.solid;
  const auto pore_side = [&](double x) { return pore_low ? x < thr : x > thr; };
  std::vector<std::int64_t> cand;  // linear indices
  for (std::int64_t z = 0; z < v.nz(); z += pstride)
    for (std::int64_t y = 0; y < v.ny(); y += pstride)
      for (std::int64_t x = 0; x < v.nx(); x += pstride) {
        const Vec3 q(x, y, z);
        const std::int64_t cx = static_cast<std::int64_t>(x / cell), cy = static_cast<std::int64_t>(y / cell),
                           cz = static_cast<std::int64_t>(z / cell);
        bool near = false;
        for (std::int64_t dz = -1; dz <= 1 && !near; ++dz)
          for (std::int64_t dy = -1; dy <= 1 && !near; ++dy)
            for (std::int64_t dx = -1; dx <= 1 && !near; ++dx) {
              const std::int64_t a = cx + dx, b = cy + dy, c = cz + dz;
              if (a < 0 || b < 0 || c < 0 || a >= gx || b >= gy || c >= gz) continue;
              for (std::int32_t k : grid[a + gx * (b + gy * c)]) {
                const double lim = s[k].radius_vox + margin;
                if ((q - s[k].centre_vox).squaredNorm() < lim * lim) {
                  near = true;
                  break;
                }
              }
            }
        const double val = static_cast<double>(v(x, y, z));
        if (!near && val != mask && pore_side(val)) cand.push_back(x + v.nx() * (y + v.ny() * z));
      }
  const auto voxel_of = [&](std::int64_t i) {
    return Eigen::Array<std::int64_t, 3, 1>(i % v.nx(), (i / v.nx()) % v.ny(), i / (v.nx() * v.ny()));
  };
  // At most ~5e4 of them are probed (the mean of 5e4 noise samples is known to 1/220 of their sigma:
  // at SNR 5, 1e-3 of the contrast).
  const std::size_t cstride = std::max<std::size_t>(1, cand.size() / 50000);
  std::vector<Eigen::Vector3d> probes;
  for (int dz = -1; dz <= 1; ++dz)
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx)
        if (dx != 0 || dy != 0 || dz != 0)
          for (double r : {0.5 * margin, margin}) probes.push_back(r * Vec3(dx, dy, dz).normalized());
  const std::int64_t num_probed = static_cast<std::int64_t>((cand.size() + cstride - 1) / cstride);
  std::vector<char> keep(static_cast<std::size_t>(num_probed), 0);
#pragma omp parallel for schedule(static)
  for (std::int64_t k = 0; k < num_probed; ++k) {
    const auto q = voxel_of(cand[static_cast<std::size_t>(k) * cstride]);
    bool clear = true;
    for (const Vec3& o : probes) {
      // A probe outside the volume (NaN) tells nothing.
      const double m = BlockMean2(v, q(0) + static_cast<std::int64_t>(std::floor(o.x())),
                                  q(1) + static_cast<std::int64_t>(std::floor(o.y())),
                                  q(2) + static_cast<std::int64_t>(std::floor(o.z())), mask);
      if (!std::isnan(m) && !pore_side(m)) {
        clear = false;
        break;
      }
    }
    keep[static_cast<std::size_t>(k)] = clear;
  }
  std::vector<float> pore;
  for (std::int64_t k = 0; k < num_probed; ++k)
    if (keep[static_cast<std::size_t>(k)]) {
      const auto q = voxel_of(cand[static_cast<std::size_t>(k) * cstride]);
      pore.push_back(static_cast<float>(v(q(0), q(1), q(2))));
    }
  if (pore.size() >= 500) {
    g.pore = TrimmedMean(pore, thr);
  } else if (warnings) {
    warnings->push_back("too few pore voxels far from the spheres (" + std::to_string(pore.size()) +
                        "): pore grey level kept from the histogram");
  }
  g.threshold = 0.5 * (g.pore + g.solid);
  g.method = start.method + "+spheres";
  return g;
}

// Voxels at an integer data type's lowest or highest value: how many, and how many of them have
// their +x neighbour at the same value (a run: a mask, e.g. the corners outside a reconstruction's
// field of view set to 0, has nearly all of them in runs; clipped noise, independent per voxel, about
// as many as the clipped share). Floating-point data: the voxels at exactly 0 (a mask only).
struct AtLimit {
  std::int64_t count = 0, in_runs = 0;
  double value = 0.0;
};
template <typename T>
std::array<AtLimit, 2> CountAtTypeLimits(const Volume<T>& v) {
  // Integers: the lowest and the highest value; floating point: 0 only (NaN never compares equal).
  std::array<AtLimit, 2> out;
  if constexpr (std::is_integral_v<T>) {
    out[0].value = static_cast<double>(std::numeric_limits<T>::lowest());
    out[1].value = static_cast<double>(std::numeric_limits<T>::max());
  } else {
    out[1].value = std::numeric_limits<double>::quiet_NaN();
  }
  const T lo = static_cast<T>(out[0].value);
  const T hi = std::is_integral_v<T> ? static_cast<T>(out[1].value) : std::numeric_limits<T>::quiet_NaN();
  const T* d = v.data();
  const std::int64_t nx = v.nx(), rows = v.ny() * v.nz();
  std::int64_t at_lo = 0, at_hi = 0, run_lo = 0, run_hi = 0;
#pragma omp parallel for reduction(+ : at_lo, at_hi, run_lo, run_hi) schedule(static)
  for (std::int64_t r = 0; r < rows; ++r) {
    const T* row = d + r * nx;
    for (std::int64_t x = 0; x < nx; ++x) {
      const bool next = x + 1 < nx;
      if (row[x] == lo) ++at_lo, run_lo += next && row[x + 1] == lo;
      if (row[x] == hi) ++at_hi, run_hi += next && row[x + 1] == hi;
    }
  }
  out[0].count = at_lo, out[0].in_runs = run_lo;
  out[1].count = at_hi, out[1].in_runs = run_hi;
  return out;
}

// A warning when more than 0.1 % of the voxels sit at a limit of the data type.
// - Scattered (clipped noise): the noise of the phase next to the limit is cut off, which biases that
//   phase's grey level (its mean) and the density from grey levels; seen on a 16-bit phantom whose
//   pore level (3,000) lay 0.8 noise sigmas above 0 (SNR 5): a fifth of the pore voxels at 0, the pore
//   level 3,429, the density 0.003-0.004 low.
// - In runs (more than half of them beside another, e.g. a field-of-view mask): those voxels are not
//   a phase but enter the histogram and the grey-level density as data.
// Returns the mask's value (NaN when there is none): it is left out of the grey-level histogram and of
// the grey-level density.
template <typename T>
double CheckTypeLimits(const Volume<T>& v, std::vector<std::string>* warnings) {
  const double n = static_cast<double>(std::max<std::int64_t>(1, v.size()));
  double mask = std::numeric_limits<double>::quiet_NaN();
  for (const AtLimit& a : CountAtTypeLimits(v)) {
    if (a.count <= 0.001 * n) continue;
    const bool is_mask = a.in_runs > 0.5 * a.count;
    if (!std::is_integral_v<T> && !is_mask) continue;  // zeros in float data: only a mask is news
    std::ostringstream os;
    os.precision(3);
    os << 100.0 * a.count / n << " % of the voxels are "
       << (std::is_integral_v<T> ? "at the data type's limit " : "exactly ") << a.value;
    if (is_mask) {
      os << " in contiguous regions (a mask, e.g. outside the reconstructed field of view?): left out of the "
            "grey-level histogram and of the density from grey levels, but not of the particle density; keep "
            "segmentation.measure.roi_lo/roi_hi inside the field of view, or crop (segmentation.crop)";
      if (std::isnan(mask)) mask = a.value;
    } else {
      os << " (clipped): the grey level of the phase whose noise reaches it and the density from grey levels "
            "are biased (the particle density density_particles is not); acquire or convert with an offset "
            "that keeps the noise inside the range";
    }
    if (warnings) warnings->push_back(os.str());
  }
  return mask;
}

template <typename T>
SegmentationResult SegmentTyped(const Volume<T>& v, const SegmentationOptions& o, const ProgressCallback& progress,
                                SegmentationResult result) {
  SegmentationSummary& sum = result.summary;
  Scan& scan = result.scan;
  sum.num_voxels = v.size();
  const double vs = v.voxel_size_m();
  auto stop = [&](const std::string& stage) {
    sum.termination = "stopped";
    sum.warnings.push_back("stopped by the progress callback during " + stage);
    return result;
  };
  // Grey levels.
  StageTimer t0;
  const double mask_value = CheckTypeLimits(v, &sum.warnings);
  sum.histogram = ComputeHistogramOf(v, o.grey.histogram_bins, mask_value);
  bool two_phase = true;
  try {
    sum.grey_histogram = EstimateGreyLevels(sum.histogram, o.grey);
  } catch (const InputError& e) {
    two_phase = false;
    sum.warnings.push_back(e.what());
  }
  if (two_phase && o.grey.method != "manual") {
    const GreyLevels& g = sum.grey_histogram;
    const double spread = std::max(g.pore_sigma, g.solid_sigma);
    // An Otsu split of one noise peak gives two fitted peaks much closer than their widths; real
    // two-phase scans (even blurred and noisy, the valley filled by partial volume) do not.
    if (std::abs(g.solid - g.pore) < 1.0 * spread) {
      two_phase = false;
      sum.warnings.push_back("no two-phase contrast: histogram peaks at " + std::to_string(g.pore) + " and " +
                             std::to_string(g.solid) + " are closer than one noise sigma (" + std::to_string(spread) +
                             "); no particles. Set segmentation.grey.method = manual if the scan has one phase");
    }
  }
  sum.grey = sum.grey_histogram;
  t0.Stop(sum, "grey");
  if (!two_phase) return result;
  if (progress && !progress({"segment", 0.05, "grey levels"})) return stop("grey levels");

  // Candidates.
  t0 = StageTimer();
  CandidateStats cs;
  auto cands = DetectCandidates(v, sum.grey, o.candidates, o.slabs, &cs, progress);
  t0.Stop(sum, "candidates");
  sum.num_local_maxima = cs.local_maxima;
  sum.slabs = cs.slabs;
  sum.slab_slices = cs.slab_slices;
  sum.halo_slices = cs.halo_slices;
  sum.peak_working_bytes = std::max(sum.peak_working_bytes, cs.peak_slab_bytes);
  if (cs.stopped) return stop("candidates");
  std::int64_t too_big = 0;
  std::erase_if(cands, [&](const Candidate& c) {
    const bool big = c.radius_vox > o.candidates.max_radius_vox;
    too_big += big ? 1 : 0;
    return big;
  });
  if (too_big > 0)
    sum.warnings.push_back(std::to_string(too_big) + " distance maxima above candidates.max_radius_vox = " +
                           std::to_string(o.candidates.max_radius_vox) + " dropped (all-solid region?)");
  sum.num_candidates = static_cast<std::int64_t>(cands.size());

  // Refinement.
  t0 = StageTimer();
  RefineStats rs;
  RefineOptions ro = o.refine;
  const auto refined = RefineSpheres(v, cands, sum.grey, ro, &rs, progress);
  t0.Stop(sum, "refine");
  if (rs.stopped) return stop("refinement");
  sum.edge_sigma_vox = rs.edge_sigma_vox;
  sum.edge_sigma_estimated = rs.edge_sigma_estimated;
  sum.num_rejected = rs.rejected;
  sum.num_from_solid = rs.from_unexplained_solid;
  sum.num_outliers_refitted = rs.outliers_refitted;
  if (rs.unexplained_search_given_up)
    sum.warnings.push_back("over 2 % of the volume is solid that no fitted sphere explains (particles that are not "
                           "spheres, or solid the candidates missed); the search for missed spheres in it was skipped");
  std::vector<SphereVox> spheres;
  std::vector<const RefinedSphere*> kept;
  for (const auto& r : refined) {
    if (!r.valid) continue;
    spheres.push_back({r.centre_vox, r.radius_vox, r.centre_sigma_vox, r.radius_sigma_vox, r.pore_grey, r.solid_grey});
    kept.push_back(&r);
  }
  if (progress && !progress({"segment", 0.7, "spheres refined"})) return stop("refinement");
  if (spheres.empty()) {
    sum.warnings.push_back("no spheres found" + std::string(cands.empty() ? " (no distance maxima)" : "") +
                           "; if the solid is the " + std::string(o.grey.polarity == "bright" ? "dark" : "bright") +
                           " phase set segmentation.grey.polarity = " + (o.grey.polarity == "bright" ? "dark" : "bright"));
  }

  // Pure-phase levels.
  t0 = StageTimer();
  if (o.grey.refine_from_spheres && o.grey.method != "manual" && !spheres.empty())
    sum.grey = LevelsFromSpheres(v, spheres, rs.edge_sigma_vox, mask_value, sum.grey, &sum.warnings);
  t0.Stop(sum, "levels");

  // Contacts.
  t0 = StageTimer();
  const double data_sigma = o.refine.psf_sigma_vox > 0
                                ? std::sqrt(o.refine.psf_sigma_vox * o.refine.psf_sigma_vox + 1.0 / 12.0)
                                : EstimateDataSigma(v, spheres, sum.grey, std::sqrt(std::max(0.04, rs.edge_sigma_vox * rs.edge_sigma_vox - 1.0 / 6.0)));
  sum.data_sigma_vox = data_sigma;
  SmoothLocalLevels(&spheres, sum.grey, v.shape());
  const auto contacts = MeasureContacts(v, spheres, sum.grey, data_sigma, o.contacts, &sum.neck_fillet_share);
  t0.Stop(sum, "contacts");

  // Scan tables in metres.
  ParticleSet& ps = scan.particles;
  ps.reserve(static_cast<std::int64_t>(spheres.size()));
  for (std::size_t k = 0; k < spheres.size(); ++k) {
    const RefinedSphere& r = *kept[k];
    ps.Add(static_cast<ParticleId>(k), v.VoxelToWorld(r.centre_vox), r.radius_vox * vs);
    ps.flags.back() = r.flags;
    // The reported sigmas include the neighbours' errors (PropagateNeighbourErrors).
    ps.quality.push_back({r.residual_vox * vs, r.centre_sigma_marginal_vox * vs, r.radius_sigma_marginal_vox * vs,
                          r.num_profiles});
    sum.num_poor_fit += (r.flags & kParticlePoorFit) ? 1 : 0;
    sum.num_touching_border += (r.flags & kParticleTouchesBorder) ? 1 : 0;
    // Marker holes found by the fit: the particles of a scan have the identity orientation, so the
    // body frame is the world frame of this scan (tracking relates the scans' frames).
    for (const DetectedHole& h : r.holes)
      scan.markers.Add(static_cast<ParticleId>(k), h.direction, 2.0 * h.half_width_vox * vs, h.depth_vox * vs,
                       MarkerShape::kBox);
  }
  sum.num_markers = scan.markers.size();
  std::vector<double> evidence(static_cast<std::size_t>(scan.contacts.size()), std::numeric_limits<double>::quiet_NaN());
  std::vector<double> probability(static_cast<std::size_t>(scan.contacts.size()), std::numeric_limits<double>::quiet_NaN());
  for (const auto& c : contacts) {
    scan.contacts.Add(static_cast<ParticleId>(c.i), static_cast<ParticleId>(c.j), c.overlap_vox * vs,
                      c.neck_radius_vox * vs, c.flags);
    evidence.push_back(c.measured ? c.evidence : std::numeric_limits<double>::quiet_NaN());
    probability.push_back(c.contact_probability);
    sum.num_contacts += (c.flags & kContactNeck) ? 1 : 0;
    sum.num_ambiguous += (c.flags & kContactAmbiguous) ? 1 : 0;
  }
  scan.contacts.evidence = std::move(evidence);
  scan.contacts.probability = std::move(probability);
  sum.num_particles = ps.size();

  // Density and coordination.
  t0 = StageTimer();
  std::array<std::int64_t, 3> lo = o.measure.roi_lo, hi = o.measure.roi_hi;
  const std::array<std::int64_t, 3> n{v.nx(), v.ny(), v.nz()};
  for (int a = 0; a < 3; ++a) {
    if (hi[a] == 0) hi[a] = n[a];
    if (hi[a] > n[a] || lo[a] >= hi[a])
      throw InputError("segmentation.measure.roi = [" + std::to_string(lo[a]) + ", " + std::to_string(hi[a]) +
                       ") in axis " + std::to_string(a) + ". Violated constraint: inside the (cropped) volume extent " +
                       std::to_string(n[a]));
  }
  double gsum = 0.0;
  std::int64_t gcount = 0;
#pragma omp parallel for reduction(+ : gsum, gcount) schedule(static)
  for (std::int64_t z = lo[2]; z < hi[2]; ++z)
    for (std::int64_t y = lo[1]; y < hi[1]; ++y) {
      const T* row = v.data() + v.Index(0, y, z);
      for (std::int64_t x = lo[0]; x < hi[0]; ++x) {
        const double g = static_cast<double>(row[x]);
        if (std::isfinite(g) && g != mask_value) gsum += g, ++gcount;
      }
    }
  if (gcount > 0) scan.density_voxels = (gsum / gcount - sum.grey.pore) / (sum.grey.solid - sum.grey.pore);
  Box3 box;
  box.lo = v.VoxelToWorld(Vec3(lo[0] - 0.5, lo[1] - 0.5, lo[2] - 0.5));
  box.hi = v.VoxelToWorld(Vec3(hi[0] - 0.5, hi[1] - 0.5, hi[2] - 0.5));
  const double roi_voxels = static_cast<double>(hi[0] - lo[0]) * (hi[1] - lo[1]) * (hi[2] - lo[2]);
  const double spacing_vox = std::max(o.measure.particle_density_spacing_vox, std::cbrt(roi_voxels / 2e6));
  scan.density_particles = SolidFractionInBox(ps, box, spacing_vox * vs);
  // Sanity: the fitted spheres should fill most of the solid phase (0.88-1.0 on our phantoms, the
  // bundled sample and independent ones, also with a third of the particles cut by the faces). The
  // pore phase fitted as spheres (a scan with the solid dark under the default polarity bright)
  // filled 0.51 of it, without any other sign.
  if (!ps.empty() && scan.density_voxels > 0.05 && scan.density_particles < 0.75 * scan.density_voxels) {
    std::ostringstream w;
    w << "the fitted spheres fill only " << scan.density_particles << " of the volume against a solid fraction of "
      << scan.density_voxels << " from the grey levels (less than 0.75 of it): the solid is not well described by the "
      << "spheres found";
    if (o.grey.method != "manual")
      w << "; if the solid is the " << (o.grey.polarity == "dark" ? "bright" : "dark")
        << " phase, set segmentation.grey.polarity = " << (o.grey.polarity == "dark" ? "bright" : "dark") << " (or auto)";
    sum.warnings.push_back(w.str());
  }
  if (!ps.empty()) {
    double mean_r = 0.0;
    for (double r : ps.radius_m) mean_r += r;
    mean_r /= static_cast<double>(ps.size());
    const Coordination z = ComputeCoordination(ps, scan.contacts, o.measure.interior_border_factor * mean_r);
    scan.coordination_all = z.all;
    scan.coordination_interior = z.num_interior > 0 ? z.interior : std::nan("");
    scan.coordination_all_confirmed = z.all_confirmed;
    scan.coordination_interior_confirmed = z.num_interior > 0 ? z.interior_confirmed : std::nan("");
  }
  t0.Stop(sum, "measure");
  if (progress) progress({"segment", 1.0, std::to_string(ps.size()) + " particles"});
  return result;
}

// Resolves segmentation.grey.polarity = auto from the volume (EstimatePolarity with the histogram's
// levels) into the returned options; records the decision in the summary and the log.
template <typename T>
SegmentationOptions ResolvePolarity(const Volume<T>& v, const SegmentationOptions& o, SegmentationSummary& sum) {
  SegmentationOptions r = o;
  sum.polarity_source = "given";
  if (o.grey.polarity == "auto" && o.grey.method == "manual") {
    r.grey.polarity = o.grey.solid_grey > o.grey.pore_grey ? "bright" : "dark";
    sum.polarity_source = "manual levels";
  } else if (o.grey.polarity == "auto") {
    r.grey.polarity = "bright";
    sum.polarity_source = "auto";
    GreyLevels g;
    try {
      // Without a field-of-view mask (its warning comes from the grey-level step).
      const double mask = CheckTypeLimits(v, nullptr);
      g = EstimateGreyLevels(ComputeHistogramOf(v, o.grey.histogram_bins, mask), r.grey);
    } catch (const InputError&) {
      sum.polarity_source = "auto: no two phases";  // reported by the grey-level step
    }
    if (sum.polarity_source == "auto") {
      const PolarityEstimate e = EstimatePolarity(v, g, o.candidates);
      sum.polarity_coverage_bright = e.coverage_bright;
      sum.polarity_coverage_dark = e.coverage_dark;
      r.grey.polarity = e.bright ? "bright" : "dark";
      std::ostringstream msg;
      msg << "segment: polarity auto: solid " << r.grey.polarity << " (coverage of each phase by the balls of its distance maxima: bright "
          << e.coverage_bright << ", dark " << e.coverage_dark << ")";
      if (!e.confident) {
        msg << "; ambiguous (the coverages differ by less than 0.03): set segmentation.grey.polarity = bright or dark";
        sum.warnings.push_back(msg.str());
        LogWarn(msg.str());
      } else {
        LogInfo(msg.str());
      }
    }
  }
  sum.polarity = r.grey.polarity;
  return r;
}

// Pre-processing that needs a float copy; returns false when nothing is to be done.
template <typename T>
bool NeedsFloatCopy(const Volume<T>& v, const SegmentationOptions& o) {
  bool non_finite = false;
  if constexpr (std::is_floating_point_v<T>) {
    for (const T x : v.span())
      if (!std::isfinite(x)) {
        non_finite = true;
        break;
      }
  }
  return o.crop.enabled || o.denoise.method != "none" || o.rings.enabled || non_finite;
}

template <typename T>
SegmentationResult SegmentEntry(const Volume<T>& v, const SegmentationOptions& o, const ProgressCallback& progress) {
  o.Check();
  ThreadScope threads(o.threads);
  if (v.empty()) throw InputError("segment: the volume is empty (shape " + v.shape().ToString() + ")");
  SegmentationResult result;
  ScanInfo& info = result.scan.info;
  info.voxel_size_m = v.voxel_size_m();
  info.shape = v.shape();
  info.origin_m = v.origin_m();
  const StageTimer t_all;
  if (!NeedsFloatCopy(v, o)) {
    StageTimer t0;
    const SegmentationOptions resolved = ResolvePolarity(v, o, result.summary);
    t0.Stop(result.summary, "polarity");
    result = SegmentTyped(v, resolved, progress, std::move(result));
    t_all.Stop(result.summary, "total");
    return result;
  }
  StageTimer t0;
  // Crop box.
  std::array<std::int64_t, 3> lo{0, 0, 0}, hi{v.nx(), v.ny(), v.nz()};
  if (o.crop.enabled) {
    for (int a = 0; a < 3; ++a) {
      lo[a] = o.crop.lo[a];
      if (o.crop.hi[a] != 0) hi[a] = o.crop.hi[a];
      if (hi[a] > std::array<std::int64_t, 3>{v.nx(), v.ny(), v.nz()}[a] || lo[a] >= hi[a])
        throw InputError("segmentation.crop = [" + std::to_string(lo[a]) + ", " + std::to_string(hi[a]) +
                         ") in axis " + std::to_string(a) + ". Violated constraint: inside the volume shape " +
                         v.shape().ToString());
    }
  }
  VolumeF32 work(Shape3{hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]}, 0.0f, v.voxel_size_m());
  work.set_origin_m(v.VoxelToWorld(Vec3(lo[0], lo[1], lo[2])));
  std::int64_t bad = 0, first_bad = -1;
  for (std::int64_t z = 0; z < work.nz(); ++z)
    for (std::int64_t y = 0; y < work.ny(); ++y)
      for (std::int64_t x = 0; x < work.nx(); ++x) {
        const float g = static_cast<float>(v(x + lo[0], y + lo[1], z + lo[2]));
        if (!std::isfinite(g)) {
          if (first_bad < 0) first_bad = v.Index(x + lo[0], y + lo[1], z + lo[2]);
          ++bad;
        }
        work(x, y, z) = g;
      }
  StageTimer t_pol;
  const SegmentationOptions resolved = ResolvePolarity(work, o, result.summary);  // non-finite voxels skipped
  t_pol.Stop(result.summary, "polarity");
  if (bad > 0) {
    if (!o.grey.replace_non_finite)
      throw InputError("segment: the volume has " + std::to_string(bad) + " NaN/Inf voxels (first at index " +
                       std::to_string(first_bad) + "); set segmentation.grey.replace_non_finite = true to treat them as pore");
    // Replace by the pore level of the finite voxels' histogram.
    const GreyLevels g = EstimateGreyLevels(ComputeHistogramOf(work, o.grey.histogram_bins), resolved.grey);
    for (auto& x : work.span())
      if (!std::isfinite(x)) x = static_cast<float>(g.pore);
    result.summary.warnings.push_back(std::to_string(bad) + " NaN/Inf voxels replaced by the pore level");
  }
  if (o.rings.enabled) SuppressRings(work, o.rings);
  if (o.denoise.method != "none") work = Denoise(work, o.denoise);
  t0.Stop(result.summary, "preprocess");
  result.summary.peak_working_bytes = work.size() * static_cast<std::int64_t>(sizeof(float));
  result = SegmentTyped(work, resolved, progress, std::move(result));
  t_all.Stop(result.summary, "total");
  return result;
}

}  // namespace

SegmentationResult SegmentScan(const AnyVolume& volume, const SegmentationOptions& options,
                               const ProgressCallback& progress) {
  return std::visit([&](const auto& v) { return SegmentEntry(v, options, progress); }, volume);
}

SegmentationResult SegmentScan(const VolumeF32& volume, const SegmentationOptions& options,
                               const ProgressCallback& progress) {
  return SegmentEntry(volume, options, progress);
}

}  // namespace tomosinter
