// Contacts benchmark: gap-versus-neck decisions on seeded pairs of spheres with known truth.
// Each case renders 2 x 2 x 2 cells of 64^3 voxels, one pair per cell (radii 9-13 voxels, random
// link direction), either separated by a surface gap g or joined by a Coble neck of radius a
// (overlap h = a^2 / 2 R_eq, torus fillet) or by a plain lens (overlapping spheres, no fillet, the neck
// radius the intersection circle's: what a simpler phantom generator draws), at a given PSF blur and
// SNR, two marker holes per sphere
// (kept off the link). The whole segmentation runs (sphere fit, estimated blur, contacts; manual grey
// levels); the pairs are matched to the
// truth and the table prints, per case, the confirmed necks, ambiguous and dropped pairs, precision
// and recall of necks of a >= 1.5 voxel (issue 4), the neck radius error RMS and its mean (bias).
// Usage: necks_bench [seeds=2] [truth_spheres=0]
//   truth_spheres = 1 measures the contacts on the true spheres (MeasureContacts alone).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <random>
#include <string>
#include <vector>

#include "core/measure.h"
#include "phantom/render.h"
#include "segmentation/necks.h"
#include "segmentation/segment.h"

using namespace tomosinter;

namespace {

struct Case {
  double gap = 0.0;   // > 0: separated pair with this surface gap (voxels)
  double neck = 0.0;  // > 0: Coble neck of this radius (voxels)
  bool lens = false;  // with neck > 0: a plain lens whose intersection circle has that radius
  double blur = 1.0, snr = 10.0;
};

struct Tally {
  int pairs = 0, necks = 0, ambiguous = 0, dropped = 0, other = 0;
  double se = 0.0, sum = 0.0;
  int n_err = 0;
};

struct Scene {
  ParticleSet particles;
  ContactSet contacts;
  MarkerSet markers;
  phantom::RenderOptions render;
  std::vector<std::pair<int, int>> pairs;  // ids of each pair
};

Scene MakeScene(const Case& c, unsigned seed) {
  Scene s;
  std::mt19937 rng(seed * 7877u + 101u);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::normal_distribution<double> nd(0.0, 1.0);
  constexpr int kCell = 64, kCells = 2;
  const double vs = 1e-6;
  int id = 0;
  for (int cz = 0; cz < kCells; ++cz)
    for (int cy = 0; cy < kCells; ++cy)
      for (int cx = 0; cx < kCells; ++cx) {
        const double r1 = 9.0 + 4.0 * u(rng), r2 = 9.0 + 4.0 * u(rng);
        Vec3 n(nd(rng), nd(rng), nd(rng));
        n.normalize();
        const double r_eq = 2.0 * r1 * r2 / (r1 + r2);
        double d = c.neck > 0 ? r1 + r2 - c.neck * c.neck / (2.0 * r_eq) : r1 + r2 + c.gap;
        if (c.lens) {  // the distance whose intersection circle has radius c.neck (bisection)
          double lo = std::max(r1, r2), hi = r1 + r2;
          for (int it = 0; it < 100; ++it) {
            const double m = 0.5 * (lo + hi), x = (m * m + r1 * r1 - r2 * r2) / (2.0 * m);
            (r1 * r1 - x * x > c.neck * c.neck ? lo : hi) = m;
          }
          d = 0.5 * (lo + hi);
        }
        const Vec3 mid = Vec3((cx + 0.5) * kCell, (cy + 0.5) * kCell, (cz + 0.5) * kCell) +
                         Vec3(u(rng) - 0.5, u(rng) - 0.5, u(rng) - 0.5);
        const Vec3 c1 = mid - 0.5 * d * n, c2 = mid + 0.5 * d * n;
        s.particles.Add(id, c1 * vs, r1 * vs);
        s.particles.Add(id + 1, c2 * vs, r2 * vs);
        if (c.neck > 0 && !c.lens) s.contacts.Add(id, id + 1, (r1 + r2 - d) * vs, c.neck * vs, kContactNeck);
        for (int p = 0; p < 2; ++p)
          for (int m = 0; m < 2; ++m) {
            Vec3 dir(nd(rng), nd(rng), nd(rng));
            dir.normalize();
            // Keep the holes off the link (a hole in the neck is another case).
            if (std::abs(dir.dot(n)) > 0.7) dir = (dir - 1.2 * dir.dot(n) * n).normalized();
            s.markers.Add(id + p, dir, 2.5 * vs, 3.5 * vs);
          }
        s.pairs.emplace_back(id, id + 1);
        id += 2;
      }
  s.render.shape = Shape3{kCell * kCells, kCell * kCells, kCell * kCells};
  s.render.voxel_size_m = vs;
  s.render.apply_imaging = true;
  s.render.imaging.pore_grey = 0.1;
  s.render.imaging.solid_grey = 1.0;
  s.render.imaging.psf_sigma_vox = c.blur;
  s.render.imaging.noise = c.snr > 0 ? phantom::NoiseKind::kGaussian : phantom::NoiseKind::kNone;
  s.render.imaging.snr = c.snr > 0 ? c.snr : 20.0;
  s.render.imaging.seed = seed;
  return s;
}

// Nearest detected sphere index for truth id `t` (-1 if none within half a radius).
std::int64_t Match(const ParticleSet& det, const ParticleSet& truth, int t) {
  const auto k = truth.IndexOf(t);
  std::int64_t best = -1;
  double bd = 0.5 * truth.radius_m[k];
  for (std::int64_t i = 0; i < det.size(); ++i) {
    const double dist = (det.position_m[i] - truth.position_m[k]).norm();
    if (dist < bd) bd = dist, best = i;
  }
  return best;
}

void RunCase(const Case& c, int seeds, bool truth_spheres, Tally& t, bool verbose) {
  for (int seed = 1; seed <= seeds; ++seed) {
    const Scene s = MakeScene(c, static_cast<unsigned>(seed));
    const VolumeF32 v = phantom::RenderScan(s.particles, s.contacts, s.markers, s.render);
    std::vector<PairContact> pcs;
    ParticleSet det;
    std::vector<std::int64_t> det_ids;
    if (truth_spheres) {
      std::vector<SphereVox> spheres;
      for (std::int64_t i = 0; i < s.particles.size(); ++i)
        spheres.push_back({s.particles.position_m[i] * 1e6, s.particles.radius_m[i] * 1e6});
      const GreyLevels levels{0.1, 1.0, 0.55, 0.0, 0.0, "manual"};
      const double sigma = EstimateDataSigma(v, spheres, levels, 1.0);
      pcs = MeasureContacts(v, spheres, levels, sigma, ContactOptions{});
      det = s.particles;
    } else {
      // Manual grey levels (the rendered ones): with ~4 % solid the histogram's solid peak is lost at
      // SNR 5, and this bench measures the contacts, not the grey levels.
      SegmentationOptions o;
      o.grey.method = "manual";
      o.grey.pore_grey = 0.1;
      o.grey.solid_grey = 1.0;
      const SegmentationResult r = SegmentScan(v, o);
      det = r.scan.particles;
      for (std::int64_t k = 0; k < r.scan.contacts.size(); ++k) {
        PairContact pc;
        pc.i = det.IndexOf(r.scan.contacts.i[k]);
        pc.j = det.IndexOf(r.scan.contacts.j[k]);
        pc.neck_radius_vox = r.scan.contacts.neck_radius_m[k] * 1e6;
        pc.overlap_vox = r.scan.contacts.overlap_m[k] * 1e6;
        pc.flags = r.scan.contacts.flags[k];
        pcs.push_back(pc);
      }
    }
    for (const auto& [ta, tb] : s.pairs) {
      const std::int64_t a = Match(det, s.particles, ta), b = Match(det, s.particles, tb);
      ++t.pairs;
      if (a < 0 || b < 0) {
        ++t.other;
        continue;
      }
      const PairContact* hit = nullptr;
      for (const auto& pc : pcs)
        if ((pc.i == a && pc.j == b) || (pc.i == b && pc.j == a)) hit = &pc;
      if (!hit) {
        ++t.dropped;
      } else if (hit->flags & kContactAmbiguous) {
        ++t.ambiguous;
      } else if (hit->flags & kContactNeck) {
        ++t.necks;
        if (c.neck > 0) {
          t.se += std::pow(hit->neck_radius_vox - c.neck, 2);
          t.sum += hit->neck_radius_vox - c.neck;
          ++t.n_err;
        }
      } else {
        ++t.other;
      }
      if (verbose && hit)
        std::printf("    pair %d-%d flags %u a %.2f overlap %.2f\n", ta, tb, hit->flags, hit->neck_radius_vox,
                    hit->overlap_vox);
    }
  }
}

}  // namespace

int main(int argc, char** argv) {
  const int seeds = argc > 1 ? std::atoi(argv[1]) : 2;
  const bool truth_spheres = argc > 2 && std::atoi(argv[2]) != 0;
  const bool verbose = std::getenv("NECKS_BENCH_VERBOSE") != nullptr;
  std::vector<double> blurs{0.7, 1.0, 1.5}, snrs{5.0, 10.0, 20.0};
  if (const char* b = std::getenv("NECKS_BENCH_BLUR")) blurs = {std::atof(b)};
  if (const char* q = std::getenv("NECKS_BENCH_SNR")) snrs = {std::atof(q)};
  std::vector<Case> kinds;
  for (const double g : {0.2, 0.5, 1.0, 1.5, 2.0}) kinds.push_back({g, 0.0});
  for (const double a : {1.0, 1.5, 2.0, 3.0, 4.5, 6.0}) kinds.push_back({0.0, a});
  for (const double a : {1.5, 2.0, 3.0, 4.5}) kinds.push_back({0.0, a, true});
  std::printf("%-9s %5s %5s %6s %6s %6s %6s %6s %8s %9s %8s %8s\n", "case", "blur", "snr", "pairs", "necks",
              "ambig", "drop", "other", "neck_rms", "neck_bias", "prec", "recall");
  for (const double blur : blurs)
    for (const double snr : snrs) {
      int tp = 0, fp = 0, fn = 0;  // necks of a >= 1.5 against gaps (ambiguous counted neither way)
      const auto t0 = std::chrono::steady_clock::now();
      for (Case c : kinds) {
        c.blur = blur, c.snr = snr;
        Tally t;
        RunCase(c, seeds, truth_spheres, t, verbose);
        const std::string name = c.neck > 0 ? (c.lens ? "lens " : "neck ") + std::to_string(c.neck).substr(0, 3)
                                            : "gap " + std::to_string(c.gap).substr(0, 3);
        std::printf("%-9s %5.2f %5.1f %6d %6d %6d %6d %6d %8.3f %+9.3f\n", name.c_str(), blur, snr, t.pairs, t.necks,
                    t.ambiguous, t.dropped, t.other, t.n_err ? std::sqrt(t.se / t.n_err) : NAN,
                    t.n_err ? t.sum / t.n_err : NAN);
        if (c.neck >= 1.5) tp += t.necks, fn += t.pairs - t.necks;
        if (c.gap > 0) fp += t.necks;
      }
      const double secs = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      std::printf("%-9s %5.2f %5.1f %6s %6s %6s %6s %6s %8s %9s %8.3f %8.3f  (%.1f s)\n", "total", blur, snr, "", "",
                  "", "", "", "", "", tp + fp ? static_cast<double>(tp) / (tp + fp) : NAN,
                  tp + fn ? static_cast<double>(tp) / (tp + fn) : NAN, secs);
    }
  return 0;
}
