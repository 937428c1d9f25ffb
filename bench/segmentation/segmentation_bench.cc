// Segmentation benchmark: speed (voxels/s, particles/s, peak memory) on a large necked lattice, the
// error curves versus SNR and blur, and refinement settings (profiles, iterations, interpolation).
// Usage: segmentation_bench [edge_voxels=256] [threads=2] [radius_vox=10] [speed_only=0] [slab_budget_mib=0]
//        [model_neighbours=1] (sets segmentation.refine.model_neighbours for the speed run; the
//        default is the library's)
//        segmentation_bench cases [threads=2] [model_neighbours=1] [ONLY] [model_markers=0]   (the
//        independent-cases table only; ONLY keeps the cases whose label, e.g. "packing R 10 blur 1.5
//        snr 10", contains it, "" all; model_markers sets segmentation.refine.model_markers)
// (slab_budget_mib > 0 sets segmentation.slabs.memory_budget_bytes, to show slab-bounded memory).
// With TOMOSINTER_BENCH_MISSED=1, `cases` lists every missed neck (truth and detected overlap, neck
// radius, evidence). With TOMOSINTER_BENCH_WORST=N, `cases` also lists each case's N worst centres with their error
// vector's angle to the sphere's marker holes and the holes' angles to its nearest contact.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <map>
#include <string>

#include <omp.h>

#include "phantom/render.h"
#include "packing_scene.h"
#include "scene.h"
#include "segmentation/segment.h"

using namespace tomosinter;

namespace {

struct Errors {
  int truth = 0, found = 0, missed = 0, extra = 0;
  double centre_rms = 0, radius_rms = 0;
  double centre_p50 = 0, centre_max = 0;  // median and largest centre error (vox)
};

Errors Compare(const ParticleSet& truth, const ParticleSet& det, double vs) {
  Errors e;
  e.truth = static_cast<int>(truth.size());
  std::vector<int> hits(truth.size(), 0);
  double sr = 0;
  std::vector<double> errs;  // centre errors (vox) of the spheres not cut by the faces
  for (std::int64_t k = 0; k < det.size(); ++k) {
    std::int64_t best = -1;
    double bd = 1e30;
    for (std::int64_t t = 0; t < truth.size(); ++t) {
      const double d = (det.position_m[k] - truth.position_m[t]).norm();
      if (d < bd) bd = d, best = t;
    }
    if (best < 0 || bd > 0.5 * truth.radius_m[best]) {
      ++e.extra;
      continue;
    }
    ++hits[best];
    if (det.flags[k] & kParticleTouchesBorder) continue;
    errs.push_back(bd / vs);
    sr += std::pow((det.radius_m[k] - truth.radius_m[best]) / vs, 2);
  }
  for (int h : hits) e.missed += h == 0, e.found += h > 0, e.extra += std::max(0, h - 1);
  const std::size_t n = errs.size();
  double sc = 0;
  for (double x : errs) sc += x * x;
  e.centre_rms = n ? std::sqrt(sc / n) : 0;
  e.radius_rms = n ? std::sqrt(sr / n) : 0;
  if (n) {
    std::sort(errs.begin(), errs.end());
    e.centre_p50 = errs[errs.size() / 2];
    e.centre_max = errs.back();
  }
  return e;
}

// Confirmed necks against the truth: the truth's necks of a >= 1.5 voxel found as confirmed necks
// (kContactNeck), and confirmed necks between spheres the truth does not join. Detected spheres are
// matched to the nearest true one within half its radius.
struct NeckScore {
  int truth = 0, found = 0, confirmed = 0, false_necks = 0;
  int missed_border = 0;     // missed, at a sphere flagged as touching the volume's faces
  int missed_ambiguous = 0;  // missed elsewhere, flagged ambiguous
  int missed_bridges = 0;    // of those, necks whose spheres do not overlap in the truth (a fillet across a gap)
  int missed_ev_2_6 = 0, missed_ev_0_2 = 0, missed_ev_neg = 0;  // the ambiguous misses by 2 ln B
  double max_ev_no_neck = -1e30;  // strongest evidence of a detected pair the truth has no neck for
};
NeckScore ScoreNecks(const ParticleSet& truth, const ContactSet& truth_contacts, const ParticleSet& det,
                     const ContactSet& det_contacts, double vs) {
  NeckScore s;
  std::vector<std::int64_t> to_truth(det.size(), -1);
  for (std::int64_t k = 0; k < det.size(); ++k) {
    double bd = 1e30;
    for (std::int64_t t = 0; t < truth.size(); ++t) {
      const double d = (det.position_m[k] - truth.position_m[t]).norm();
      if (d < bd && d < 0.5 * truth.radius_m[t]) bd = d, to_truth[k] = t;
    }
  }
  auto key = [](std::int64_t a, std::int64_t b) { return std::min(a, b) * 1000003 + std::max(a, b); };
  std::map<std::int64_t, double> neck_of, overlap_of;  // truth pair -> neck radius, overlap (vox)
  for (std::int64_t c = 0; c < truth_contacts.size(); ++c)
    if (truth_contacts.flags[c] & kContactNeck) {
      const std::int64_t k = key(truth.IndexOf(truth_contacts.i[c]), truth.IndexOf(truth_contacts.j[c]));
      neck_of[k] = truth_contacts.neck_radius_m[c] / vs;
      overlap_of[k] = truth_contacts.overlap_m[c] / vs;
    }
  for (const auto& [k, a] : neck_of) s.truth += a >= 1.5;
  std::map<std::int64_t, std::uint32_t> flags_of;  // truth pair -> detected contact's flags
  std::map<std::int64_t, double> evidence_of;       // truth pair -> detected contact's evidence
  std::map<std::int64_t, std::int64_t> contact_of;  // truth pair -> detected contact's row
  const bool has_ev = det_contacts.evidence.size() == static_cast<std::size_t>(det_contacts.size());
  for (std::int64_t c = 0; c < det_contacts.size(); ++c) {
    const std::int64_t di = det.IndexOf(det_contacts.i[c]), dj = det.IndexOf(det_contacts.j[c]);
    const double ev = has_ev ? det_contacts.evidence[c] : std::nan("");
    if (to_truth[di] >= 0 && to_truth[dj] >= 0) {
      const std::int64_t k = key(to_truth[di], to_truth[dj]);
      flags_of[k] = det_contacts.flags[c];
      evidence_of[k] = ev;
      contact_of[k] = c;
      if (neck_of.count(k) == 0 && std::isfinite(ev)) s.max_ev_no_neck = std::max(s.max_ev_no_neck, ev);
    }
  }
  std::vector<std::uint32_t> truth_flags(truth.size(), 0);  // particle flags of the matched detection
  for (std::int64_t k = 0; k < det.size(); ++k)
    if (to_truth[k] >= 0) truth_flags[to_truth[k]] |= det.flags[k];
  for (const auto& [k, a] : neck_of) {
    if (a < 1.5) continue;
    const auto f = flags_of.find(k);
    if (f != flags_of.end() && (f->second & kContactNeck)) continue;
    const std::int64_t ti = k / 1000003, tj = k % 1000003;
    if ((truth_flags[ti] | truth_flags[tj]) & kParticleTouchesBorder) ++s.missed_border;
    else if (f != flags_of.end() && (f->second & kContactAmbiguous)) {
      ++s.missed_ambiguous, s.missed_bridges += overlap_of[k] <= 0.0;
      const double ev = evidence_of[k];
      if (std::getenv("TOMOSINTER_BENCH_MISSED")) {
        const std::int64_t c = contact_of[k];
        std::printf("    missed neck: truth a %.2f overlap %.3f; detected overlap %.3f neck %.2f 2 ln B %.2f\n", a,
                    overlap_of[k], det_contacts.overlap_m[c] / vs, det_contacts.neck_radius_m[c] / vs, ev);
      }
      if (ev >= 2.0) ++s.missed_ev_2_6;
      else if (ev >= 0.0) ++s.missed_ev_0_2;
      else if (ev < 0.0) ++s.missed_ev_neg;
    }
  }
  for (std::int64_t c = 0; c < det_contacts.size(); ++c) {
    if (!(det_contacts.flags[c] & kContactNeck)) continue;
    ++s.confirmed;
    const std::int64_t ti = to_truth[det.IndexOf(det_contacts.i[c])], tj = to_truth[det.IndexOf(det_contacts.j[c])];
    const auto it = ti >= 0 && tj >= 0 ? neck_of.find(key(ti, tj)) : neck_of.end();
    if (it == neck_of.end()) ++s.false_necks;
    else s.found += it->second >= 1.5;
  }
  return s;
}

// Peak resident memory (VmHWM) in MiB; ResetPeak() restarts the high-water mark (Linux).
double PeakRssMiB() {
  std::FILE* f = std::fopen("/proc/self/status", "r");
  if (!f) return -1;
  char line[256];
  double kib = -1;
  while (std::fgets(line, sizeof line, f))
    if (std::sscanf(line, "VmHWM: %lf kB", &kib) == 1) break;
  std::fclose(f);
  return kib / 1024.0;
}
double CurrentRssMiB() {
  std::FILE* f = std::fopen("/proc/self/status", "r");
  if (!f) return -1;
  char line[256];
  double kib = -1;
  while (std::fgets(line, sizeof line, f))
    if (std::sscanf(line, "VmRSS: %lf kB", &kib) == 1) break;
  std::fclose(f);
  return kib / 1024.0;
}
void ResetPeak() {
  if (std::FILE* f = std::fopen("/proc/self/clear_refs", "w")) {
    std::fputs("5", f);
    std::fclose(f);
  }
}

// Raw cache of a rendered uint16 scan: voxel size, origin, shape, then the voxels.
void WriteCachedScan(const std::string& path, const AnyVolume& scan) {
  const auto* v = std::get_if<VolumeU16>(&scan);
  std::FILE* f = v ? std::fopen(path.c_str(), "wb") : nullptr;
  if (!f) return;
  const double head[7] = {v->voxel_size_m(), v->origin_m().x(), v->origin_m().y(), v->origin_m().z(),
                          static_cast<double>(v->nx()), static_cast<double>(v->ny()), static_cast<double>(v->nz())};
  const bool ok = std::fwrite(head, sizeof head, 1, f) == 1 &&
                  std::fwrite(v->data(), sizeof(std::uint16_t), static_cast<std::size_t>(v->size()), f) ==
                      static_cast<std::size_t>(v->size());
  std::fclose(f);
  if (!ok) std::remove(path.c_str());
}
bool ReadCachedScan(const std::string& path, AnyVolume* scan) {
  std::FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) return false;
  double head[7];
  bool ok = std::fread(head, sizeof head, 1, f) == 1;
  if (ok) {
    VolumeU16 v(Shape3{static_cast<std::int64_t>(head[4]), static_cast<std::int64_t>(head[5]),
                       static_cast<std::int64_t>(head[6])},
                0, head[0]);
    v.set_origin_m(Vec3(head[1], head[2], head[3]));
    ok = std::fread(v.data(), sizeof(std::uint16_t), static_cast<std::size_t>(v.size()), f) ==
         static_cast<std::size_t>(v.size());
    if (ok) *scan = std::move(v);
  }
  std::fclose(f);
  return ok;
}

}  // namespace

// TOMOSINTER_BENCH_WORST=N (debugging): the N spheres with the largest centre errors, each with its
// error vector's angle to its marker holes and the holes' angles to its nearest contact.
void PrintWorst(const testing::LatticeScene& scene, const Scan& scan, int n) {
  const double vs = 1e-6;
  struct Row {
    double err;
    std::int64_t t, k;
  };
  std::vector<Row> rows;
  for (std::int64_t k = 0; k < scan.particles.size(); ++k) {
    if (scan.particles.flags[k] & kParticleTouchesBorder) continue;
    std::int64_t best = -1;
    double bd = 1e30;
    for (std::int64_t t = 0; t < scene.particles.size(); ++t) {
      const double d = (scan.particles.position_m[k] - scene.particles.position_m[t]).norm();
      if (d < bd) bd = d, best = t;
    }
    if (best >= 0) rows.push_back({bd / vs, best, k});
  }
  std::sort(rows.begin(), rows.end(), [](const Row& a, const Row& b) { return a.err > b.err; });
  for (int i = 0; i < std::min<int>(n, static_cast<int>(rows.size())); ++i) {
    const Row& r = rows[i];
    const Vec3 e = (scan.particles.position_m[r.k] - scene.particles.position_m[r.t]) / vs;
    const ParticleId pid = scene.particles.id[r.t];
    std::printf("    worst %d: err %.3f (%.3f %.3f %.3f) r_err %.3f", i, r.err, e.x(), e.y(), e.z(),
                (scan.particles.radius_m[r.k] - scene.particles.radius_m[r.t]) / vs);
    int contacts = 0;
    for (std::int64_t c = 0; c < scene.contacts.size(); ++c) contacts += scene.contacts.i[c] == pid || scene.contacts.j[c] == pid;
    std::printf(" contacts %d", contacts);
    for (std::int64_t m = 0; m < scene.markers.size(); ++m) {
      if (scene.markers.particle[m] != pid) continue;
      const Vec3 d = (scene.particles.world_from_particle[r.t] * scene.markers.direction_body[m]).normalized();
      double near = 180.0;
      for (std::int64_t c = 0; c < scene.contacts.size(); ++c) {
        ParticleId other = -1;
        if (scene.contacts.i[c] == pid) other = scene.contacts.j[c];
        if (scene.contacts.j[c] == pid) other = scene.contacts.i[c];
        if (other < 0) continue;
        for (std::int64_t t2 = 0; t2 < scene.particles.size(); ++t2)
          if (scene.particles.id[t2] == other) {
            const Vec3 cd = (scene.particles.position_m[t2] - scene.particles.position_m[r.t]).normalized();
            near = std::min(near, std::acos(std::clamp(cd.dot(d), -1.0, 1.0)) * 180.0 / M_PI);
          }
      }
      std::printf(" | hole (%.2f %.2f %.2f): err.dir %.2f, nearest contact %.0f deg", d.x(), d.y(), d.z(), e.normalized().dot(d), near);
    }
    std::printf("\n");
  }
}

// Marker holes reported by the segmentation (scan.markers, world frame) against the truth's: a truth
// hole is found when a reported hole of its matched particle lies within 10 degrees; the angle RMS
// over those; a reported hole farther than 10 degrees from every truth hole of its particle is extra.
struct MarkerScore {
  int truth = 0, found = 0, extra = 0;
  double angle_rms_deg = 0.0;
};
MarkerScore ScoreMarkers(const testing::LatticeScene& scene, const Scan& scan) {
  MarkerScore m;
  std::vector<std::int64_t> to_truth(scan.particles.size(), -1);
  for (std::int64_t k = 0; k < scan.particles.size(); ++k) {
    double bd = 1e30;
    for (std::int64_t t = 0; t < scene.particles.size(); ++t) {
      const double d = (scan.particles.position_m[k] - scene.particles.position_m[t]).norm();
      if (d < bd && d < 0.5 * scene.particles.radius_m[t]) bd = d, to_truth[k] = t;
    }
  }
  std::map<ParticleId, std::vector<Vec3>> truth_dirs, found_dirs;
  for (std::int64_t k = 0; k < scene.markers.size(); ++k) {
    const std::int64_t t = scene.particles.IndexOf(scene.markers.particle[k]);
    truth_dirs[scene.particles.id[t]].push_back(
        (scene.particles.world_from_particle[t] * scene.markers.direction_body[k]).normalized());
  }
  for (std::int64_t k = 0; k < scan.markers.size(); ++k) {
    const std::int64_t d = scan.particles.IndexOf(scan.markers.particle[k]);
    if (d < 0 || to_truth[d] < 0 || (scan.particles.flags[d] & kParticleTouchesBorder)) continue;
    found_dirs[scene.particles.id[to_truth[d]]].push_back(scan.markers.direction_body[k]);
  }
  auto angle = [](const Vec3& a, const Vec3& b) { return std::acos(std::clamp(a.dot(b), -1.0, 1.0)) * 180.0 / M_PI; };
  double s2 = 0.0;
  for (std::int64_t d = 0; d < scan.particles.size(); ++d) {
    if (to_truth[d] < 0 || (scan.particles.flags[d] & kParticleTouchesBorder)) continue;
    const ParticleId id = scene.particles.id[to_truth[d]];
    for (const Vec3& t : truth_dirs[id]) {
      ++m.truth;
      double best = 180.0;
      for (const Vec3& f : found_dirs[id]) best = std::min(best, angle(t, f));
      if (best < 10.0) ++m.found, s2 += best * best;
    }
    for (const Vec3& f : found_dirs[id]) {
      double best = 180.0;
      for (const Vec3& t : truth_dirs[id]) best = std::min(best, angle(t, f));
      m.extra += best >= 10.0;
    }
  }
  m.angle_rms_deg = m.found ? std::sqrt(s2 / m.found) : 0.0;
  return m;
}

// Independent cases: lattices of R = 8, 15, 30 and random (force-biased) sintered packings of
// R = 10 and 15 (packing_scene.h: random neighbour directions, 6-10 contacts, Coble necks
// a/R 0.2-0.5), and isolated spheres of R = 8 and 12 (a loose powder: no necks), two marker holes per
// sphere, at every blur and SNR of the range.
void IndependentCases(bool model_neighbours, const std::string& only, bool model_markers) {
  std::printf("independent cases (two markers per sphere, refine.model_neighbours = %d): case blur snr -> found/truth, extra, centre rms, radius rms (vox; spheres not cut by the faces), refine CPU s\n",
              model_neighbours ? 1 : 0);
  SegmentationOptions o;
  o.refine.model_neighbours = model_neighbours;
  o.refine.model_markers = model_markers;
  if (model_markers) std::printf("  refine.model_markers = true\n");
  struct Case {
    const char* name;
    bool packing;
    double radius;
    bool isolated = false;  // 16 spheres 6 voxels apart: the marker holes' effect without necks
  };
  const Case cases[] = {{"lattice R 8", false, 8.0},  {"lattice R 15", false, 15.0}, {"lattice R 30", false, 30.0},
                        {"packing R 10", true, 10.0}, {"packing R 15", true, 15.0}, {"isolated R 8", false, 8.0, true},
                        {"isolated R 12", false, 12.0, true}};
  for (const Case& c : cases)
    for (double blur : {0.7, 1.0, 1.5})
      for (double snr : {5.0, 10.0, 20.0}) {
        char label[96];
        std::snprintf(label, sizeof label, "%s blur %.1f snr %.0f", c.name, blur, snr);
        if (!only.empty() && std::string(label).find(only) == std::string::npos) continue;
        testing::LatticeScene scene;
        if (c.packing) {
          testing::PackingSceneOptions po;
          const auto e = static_cast<std::int64_t>(std::ceil(9.6 * c.radius));
          po.shape = {e, e, e};
          po.radius_vox = c.radius;
          po.blur = blur;
          po.snr = snr;
          po.seed = 5;
          scene = testing::MakePacking(po);
        } else if (c.isolated) {
          const auto e = static_cast<std::int64_t>(std::ceil(4 * (2.2 * c.radius + 6.0) + 8.0));
          const auto thin = static_cast<std::int64_t>(std::ceil(2.2 * c.radius + 16.0));
          scene = testing::MakeLattice({thin, e, e}, 1, 4, 4, c.radius, 0.1, 0.5, 6.0, 6.0, 2, 17);
          scene.render.imaging.psf_sigma_vox = blur;
          scene.render.imaging.snr = snr;
        } else {
          const int nx = c.radius > 20 ? 2 : 4, ny = c.radius > 20 ? 2 : 3;
          const auto e = static_cast<std::int64_t>(std::ceil(nx * (2.1 * c.radius + 3.0) + 8.0));
          scene = testing::MakeLattice({e, e, e}, nx, ny, ny, c.radius, 0.1, 0.5, 1.0, 3.0, 2, 17);
          scene.render.imaging.psf_sigma_vox = blur;
          scene.render.imaging.snr = snr;
        }
        const VolumeF32 v = phantom::RenderScan(scene.particles, scene.contacts, scene.markers, scene.render);
        const auto res = SegmentScan(v, o);
        const Errors e = Compare(scene.particles, res.scan.particles, 1e-6);
        const NeckScore ns = ScoreNecks(scene.particles, scene.contacts, res.scan.particles, res.scan.contacts, 1e-6);
        std::printf("  %-12s blur %.1f snr %4.0f: %d/%d extra %d  centre %.4f (median %.4f, max %.3f)  radius %.4f  refine %.2f s CPU"
                    "  necks a>=1.5: %d/%d found (missed: %d at the faces, %d ambiguous of which %d bridge a gap; 2 ln B of those"
                    " 2..6 / 0..2 / < 0: %d / %d / %d), %d false of %d confirmed, strongest pair without a truth neck 2 ln B = %.2f\n",
                    c.name, blur, snr, e.found, e.truth, e.extra, e.centre_rms, e.centre_p50, e.centre_max, e.radius_rms,
                    res.summary.cpu_s.at("refine"), ns.found, ns.truth, ns.missed_border, ns.missed_ambiguous, ns.missed_bridges,
                    ns.missed_ev_2_6, ns.missed_ev_0_2, ns.missed_ev_neg, ns.false_necks, ns.confirmed, ns.max_ev_no_neck);
        const MarkerScore ms = ScoreMarkers(scene, res.scan);
        std::printf("    marker holes: %d/%d found within 10 deg (angle RMS %.1f deg), %d extra\n", ms.found, ms.truth,
                    ms.angle_rms_deg, ms.extra);
        if (const char* w = std::getenv("TOMOSINTER_BENCH_WORST")) PrintWorst(scene, res.scan, std::atoi(w));
        std::fflush(stdout);
      }
}

int main(int argc, char** argv) {
  if (argc > 1 && std::string(argv[1]) == "cases") {
    omp_set_num_threads(argc > 2 ? std::atoi(argv[2]) : 2);
    IndependentCases(argc > 3 ? std::atoi(argv[3]) != 0 : RefineOptions{}.model_neighbours, argc > 4 ? argv[4] : "",
                     argc > 5 ? std::atoi(argv[5]) != 0 : RefineOptions{}.model_markers);
    return 0;
  }
  const std::int64_t edge = argc > 1 ? std::atoll(argv[1]) : 256;
  const int threads = argc > 2 ? std::atoi(argv[2]) : 2;
  const double radius = argc > 3 ? std::atof(argv[3]) : 10.0;
  const bool speed_only = argc > 4 && std::atoi(argv[4]) != 0;
  const std::int64_t slab_budget_mib = argc > 5 ? std::atoll(argv[5]) : 0;
  const bool model_neighbours = argc > 6 ? std::atoi(argv[6]) != 0 : RefineOptions{}.model_neighbours;
  omp_set_num_threads(threads);
  using Clock = std::chrono::steady_clock;
  // 1. Speed on a uint16 scan: lattice of R ~ 10 spheres (necks a/R = 0.3), SNR 10, blur 1.
  {
    const int per = static_cast<int>((edge - 8) / (2.1 * radius + 1));
    auto scene = testing::MakeLattice({edge, edge, edge}, per, per, per, radius, 0.1, 0.3, 0.5, 2.0, 1, 3);
    auto t0 = Clock::now();
    AnyVolume scan;
    // TOMOSINTER_BENCH_CACHE=DIR keeps the rendered scan between runs (rendering dominates at 512^3+).
    const char* cache_dir = std::getenv("TOMOSINTER_BENCH_CACHE");
    const std::string cache = cache_dir ? std::string(cache_dir) + "/segbench_" + std::to_string(edge) + "_" +
                                              std::to_string(radius) + ".u16"
                                        : std::string();
    if (!cache.empty() && ReadCachedScan(cache, &scan)) {
      std::printf("scan read from the cache %s\n", cache.c_str());
    } else {
      // In slabs, without the whole float volume (16 GiB + 32 GiB at 2048^3); bit-identical to
      // ConvertToOutput(RenderScan(...)), so caches written either way agree.
      scan = phantom::RenderScanOutput(scene.particles, scene.contacts, scene.markers, scene.render,
                                       phantom::OutputOptions{});
      if (!cache.empty()) WriteCachedScan(cache, scan);
    }
    const double t_render = std::chrono::duration<double>(Clock::now() - t0).count();
    const double rss_before = CurrentRssMiB();
    ResetPeak();
    SegmentationOptions o;
    o.threads = threads;
    if (slab_budget_mib > 0) o.slabs.memory_budget_bytes = slab_budget_mib << 20;
    o.refine.model_neighbours = model_neighbours;
    t0 = Clock::now();
    const auto res = SegmentScan(scan, o);
    const double t = std::chrono::duration<double>(Clock::now() - t0).count();
    // The lattice's y/z row pitch (2.2 R + 2) exceeds the x spacing the count per edge is set from, so
    // from 2048^3 on its outer rows lie outside the volume: only spheres centred inside are sought.
    ParticleSet inside;
    for (std::int64_t k = 0; k < scene.particles.size(); ++k) {
      const Vec3 q = scene.particles.position_m[k] / 1e-6;
      if (q.minCoeff() >= 0.0 && q.maxCoeff() < static_cast<double>(edge))
        inside.Add(scene.particles.id[k], scene.particles.position_m[k], scene.particles.radius_m[k]);
    }
    if (inside.size() < scene.particles.size())
      std::printf("  %lld of the lattice's %lld spheres are centred inside the volume; the rest are not sought\n",
                  static_cast<long long>(inside.size()), static_cast<long long>(scene.particles.size()));
    const Errors e = Compare(inside, res.scan.particles, 1e-6);
    std::printf("speed: %lld^3 uint16, %d threads: render %.1f s; segment %.2f s wall (%.2f s CPU) = %.1f Mvoxel/s, %.0f particles/s\n",
                static_cast<long long>(edge), threads, t_render, t, res.summary.cpu_s.at("total"),
                edge * edge * edge / t / 1e6, res.scan.particles.size() / t);
    std::printf("  particles %lld (truth %d, missed %d, extra %d), centre rms %.4f vox, radius rms %.4f vox\n",
                static_cast<long long>(res.scan.particles.size()), e.truth, e.missed, e.extra, e.centre_rms,
                e.radius_rms);
    std::printf("  input %.0f MiB; peak RSS during segmentation %.0f MiB (RSS before %.0f MiB, mostly the input)\n",
                edge * edge * edge * 2.0 / (1 << 20), PeakRssMiB(), rss_before);
    std::printf("  %s", res.summary.BriefReport().c_str());
  }
  if (speed_only) return 0;
  // 2. Error vs SNR and blur (96^3, 36 spheres R ~ 10, necks a/R = 0.5, one marker each).
  std::printf("\nerror curves (96^3, 36 spheres, necks a/R 0.5): blur snr -> found/missed/extra, centre rms, radius rms (vox)\n");
  for (double blur : {0.7, 1.0, 1.5})
    for (double snr : {5.0, 10.0, 20.0}) {
      auto scene = testing::MakeLattice({96, 96, 96}, 4, 3, 3, 10.0, 0.1, 0.5, 1.0, 3.0, 1, 11);
      scene.render.imaging.psf_sigma_vox = blur;
      scene.render.imaging.snr = snr;
      const VolumeF32 v = phantom::RenderScan(scene.particles, scene.contacts, scene.markers, scene.render);
      const auto res = SegmentScan(v, SegmentationOptions{});
      const Errors e = Compare(scene.particles, res.scan.particles, 1e-6);
      std::printf("  blur %.1f snr %4.0f: %d/%d/%d  centre %.4f  radius %.4f  necks %lld/%lld\n", blur, snr, e.found,
                  e.missed, e.extra, e.centre_rms, e.radius_rms, static_cast<long long>(res.summary.num_contacts),
                  static_cast<long long>(scene.contacts.size()));
    }
  // 3. Refinement settings at blur 1, SNR 10.
  std::printf("\nrefinement settings (blur 1, SNR 10): directions iterations interpolation -> centre rms, radius rms, refine wall time (CPU time)\n");
  auto scene = testing::MakeLattice({96, 96, 96}, 4, 3, 3, 10.0, 0.1, 0.5, 1.0, 3.0, 1, 11);
  const VolumeF32 v = phantom::RenderScan(scene.particles, scene.contacts, scene.markers, scene.render);
  for (int dirs : {100, 300, 0})
    for (int iters : {1, 3})
      for (std::string interp : {"trilinear", "cubic"}) {
        SegmentationOptions o;
        o.refine.num_directions = dirs;
        o.refine.iterations = iters;
        o.refine.interpolation = interp;
        const auto res = SegmentScan(v, o);
        const Errors e = Compare(scene.particles, res.scan.particles, 1e-6);
        std::printf("  %5s %d %-9s: centre %.4f radius %.4f  %.3f s (%.3f s CPU)\n", dirs ? std::to_string(dirs).c_str() : "auto",
                    iters, interp.c_str(), e.centre_rms, e.radius_rms, res.summary.timings_s.at("refine"),
                    res.summary.cpu_s.at("refine"));
      }
  return 0;
}
