// Packing statistics (density, PSD, overlaps), containers, determinism, bad options, inverse opal.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <tuple>
#include <utility>
#include <vector>

#include "core/error.h"
#include "core/measure.h"
#include "core/units.h"
#include "phantom/inverse_opal.h"
#include "phantom/packing.h"
#include "phantom/rng.h"

namespace tomosinter::phantom {
namespace {

// The acceptance: residual overlaps below 1e-3 R.
constexpr double kOverlapTol = 1e-3;

// One thread for the small test packings: with several threads on a shared, loaded machine they spend
// most of their CPU time in OpenMP barriers (k = 6 opal fill: 0.4 s CPU on one thread, 5.3 s on two).
// DeterministicForSeedAndThreads checks that the thread count does not change the result.
PackingOptions SmallPeriodic(double density) {
  PackingOptions o;
  o.num_threads = 1;
  o.container = ContainerKind::kPeriodicBox;
  o.box_size_m = Vec3::Constant(110e-6);
  o.sizes.mean_radius_m = 10e-6;
  o.target_density = density;
  o.seed = 5;
  return o;
}

TEST(PhantomPacking, PeriodicMonodisperseReachesDensityWithoutOverlap) {
  for (double density : {0.60, 0.63}) {
    const PackingOptions o = SmallPeriodic(density);
    PackingSummary s;
    const ParticleSet p = GeneratePacking(o, &s);
    EXPECT_TRUE(s.converged) << s.BriefReport();
    EXPECT_NEAR(p.SolidVolume() / o.ContainerVolume(), density, 1e-12);
    EXPECT_LT(MaxRelativeOverlap(p, o), kOverlapTol);
    EXPECT_NEAR(double(p.size()), density * o.ContainerVolume() / (4.0 / 3.0 * kPi * 1e-15), 1.0);
    for (const Vec3& x : p.position_m)
      ASSERT_TRUE((x.array() >= 0).all() && (x.array() < 110e-6).all());
    // One common radius scale within 1/(3N) of 1 fixes the density exactly.
    for (double r : p.radius_m) ASSERT_NEAR(r, 10e-6, 10e-6 / (3.0 * p.size()));
  }
}

TEST(PhantomPacking, HomogeneousInPeriodicBox) {
  // Solid fraction of each octant (periodic: no wall layer) within a few percent of the target.
  const PackingOptions o = SmallPeriodic(0.62);
  const ParticleSet p = GeneratePacking(o);
  // Replicate the periodic images near the octant borders by measuring on a shifted copy inside.
  ParticleSet images;
  ParticleId id = 1;
  for (int dz = -1; dz <= 1; ++dz)
    for (int dy = -1; dy <= 1; ++dy)
      for (int dx = -1; dx <= 1; ++dx)
        for (std::int64_t i = 0; i < p.size(); ++i)
          images.Add(id++, p.position_m[i] + 110e-6 * Vec3(dx, dy, dz), p.radius_m[i]);
  double total = 0.0;
  for (int oct = 0; oct < 8; ++oct) {
    Box3 b;
    b.lo = 55e-6 * Vec3(oct & 1, (oct >> 1) & 1, (oct >> 2) & 1);
    b.hi = b.lo + Vec3::Constant(55e-6);
    const double f = SolidFractionInBox(images, b, 1e-6);
    EXPECT_NEAR(f, 0.62, 0.06) << "octant " << oct;
    total += f / 8;
  }
  EXPECT_NEAR(total, 0.62, 2e-3);  // sampling error of the midpoint rule only
}

TEST(PhantomPacking, BoxAndCylinderWallsInteriorReachesRandomPacking) {
  // The wall layers are looser, so the whole-container density stays below the bulk value; the
  // interior (more than two diameters from every wall) reaches the 0.60-0.64 of a random packing.
  for (ContainerKind kind : {ContainerKind::kBox, ContainerKind::kCylinder}) {
    PackingOptions o;
    o.container = kind;
    o.sizes.mean_radius_m = 10e-6;
    o.box_size_m = Vec3::Constant(200e-6);  // 10 diameters
    o.cylinder_radius_m = 120e-6;           // 12 diameters wide and high
    o.cylinder_height_m = 240e-6;
    o.target_density = 0.57;
    o.seed = 9;
    o.num_threads = 1;  // see SmallPeriodic
    PackingSummary s;
    const ParticleSet p = GeneratePacking(o, &s);
    EXPECT_TRUE(s.converged) << ContainerKindName(kind) << ": " << s.BriefReport();
    EXPECT_LT(MaxRelativeOverlap(p, o), kOverlapTol);
    EXPECT_NEAR(p.SolidVolume() / o.ContainerVolume(), 0.57, 1e-12);
    // Two mean diameters (the radii carry the common scale within 1/(3N) of 1).
    EXPECT_NEAR(s.interior_margin_m, 40e-6, 40e-6 / (3.0 * p.size()));
    EXPECT_DOUBLE_EQ(s.interior_density, InteriorDensity(p, o, s.interior_margin_m));
    EXPECT_GE(s.interior_density, 0.60) << ContainerKindName(kind) << ": " << s.BriefReport();
    EXPECT_LE(s.interior_density, 0.645) << ContainerKindName(kind) << ": " << s.BriefReport();
    // No sphere crosses a wall (beyond the overlap tolerance).
    for (std::int64_t i = 0; i < p.size(); ++i) {
      const Vec3& x = p.position_m[i];
      const double r = p.radius_m[i] * (1.0 - kOverlapTol);
      if (kind == ContainerKind::kBox) {
        ASSERT_TRUE((x.array() >= r).all() && (x.array() <= o.box_size_m.array() - r).all());
      } else {
        ASSERT_LE(std::hypot(x.x() - 120e-6, x.y() - 120e-6), 120e-6 - r);
        ASSERT_TRUE(x.z() >= r && x.z() <= 240e-6 - r);
      }
    }
  }
}

TEST(PhantomPacking, InteriorDensityAgainstAnalyticVolumes) {
  PackingOptions box;
  box.container = ContainerKind::kBox;
  box.box_size_m = Vec3::Constant(100e-6);
  const double m = 20e-6, core = 60e-6 * 60e-6 * 60e-6, r = 7e-6;
  const double vs = 4.0 / 3.0 * kPi * r * r * r;
  ParticleSet p;
  p.Add(1, Vec3(m, m, m), r);                 // core corner: one eighth inside
  p.Add(2, Vec3(50e-6, 50e-6, 80e-6), r);     // on the top face: one half
  p.Add(3, Vec3(50e-6, m, 50e-6), r);         // on a side face: one half
  p.Add(4, Vec3(50e-6, 50e-6, 50e-6), r);     // inside
  p.Add(5, Vec3(10e-6, 50e-6, 50e-6), 3e-6);  // outside the core
  EXPECT_NEAR(InteriorDensity(p, box, m) * core / vs, 1.0 / 8 + 0.5 + 0.5 + 1.0, 1e-5);
  // Cylinder core (radius 30 um): a coaxial sphere wider than the core keeps
  // 4/3 pi (r^3 - (r^2 - rc^2)^(3/2)) when its z slices lie inside the core height.
  PackingOptions cyl;
  cyl.container = ContainerKind::kCylinder;
  cyl.cylinder_radius_m = 40e-6;
  cyl.cylinder_height_m = 200e-6;
  const double mc = 10e-6, rc = 30e-6, rs = 36e-6;
  ParticleSet q;
  q.Add(1, Vec3(40e-6, 40e-6, 100e-6), rs);
  const double want = 4.0 / 3.0 * kPi * (rs * rs * rs - std::pow(rs * rs - rc * rc, 1.5));
  EXPECT_NEAR(InteriorDensity(q, cyl, mc) * kPi * rc * rc * 180e-6 / want, 1.0, 1e-4);
  // An off-axis sphere across the curved core boundary (lens areas) against a fine midpoint grid.
  ParticleSet w;
  const Vec3 c(40e-6 + 27e-6, 40e-6, 100e-6);
  w.Add(1, c, 8e-6);
  double inside = 0.0;
  constexpr int kN = 160;
  const double h = 16e-6 / kN;
  for (int k = 0; k < kN; ++k)
    for (int j = 0; j < kN; ++j)
      for (int i = 0; i < kN; ++i) {
        const Vec3 x = c + Vec3(-8e-6 + (i + 0.5) * h, -8e-6 + (j + 0.5) * h, -8e-6 + (k + 0.5) * h);
        if ((x - c).norm() <= 8e-6 && std::hypot(x.x() - 40e-6, x.y() - 40e-6) <= rc) inside += h * h * h;
      }
  EXPECT_NEAR(InteriorDensity(w, cyl, mc) * kPi * rc * rc * 180e-6 / inside, 1.0, 2e-3);
  EXPECT_THROW(InteriorDensity(p, box, 50e-6), OptionError);
  EXPECT_THROW(InteriorDensity(p, box, -1e-6), OptionError);
}

TEST(PhantomPacking, LognormalSizeDistributionStatistics) {
  SizeDistributionOptions d;
  d.kind = SizeKind::kLognormal;
  d.mean_radius_m = 10e-6;
  d.sigma_radius_m = 2e-6;
  const SizeSampler sampler(d);
  Rng rng(3);
  constexpr int kN = 40000;
  double s = 0, s2 = 0;
  for (int k = 0; k < kN; ++k) {
    const double r = sampler.Sample(rng);
    s += r;
    s2 += r * r;
  }
  const double mean = s / kN, sd = std::sqrt(s2 / kN - mean * mean);
  // 5 standard errors.
  EXPECT_NEAR(mean, 10e-6, 5 * 2e-6 / std::sqrt(double(kN)));
  EXPECT_NEAR(sd / 2e-6, 1.0, 0.03);
  // The packing keeps that distribution (one common scale factor within 1/(3N) of 1).
  PackingOptions o = SmallPeriodic(0.62);
  o.box_size_m = Vec3::Constant(95e-6);
  o.sizes = d;
  const ParticleSet p = GeneratePacking(o);
  double pm = 0, pm2 = 0;
  for (double r : p.radius_m) { pm += r; pm2 += r * r; }
  pm /= p.size();
  EXPECT_NEAR(pm, 10e-6, 5 * 2e-6 / std::sqrt(double(p.size())));
  EXPECT_NEAR(std::sqrt(pm2 / p.size() - pm * pm) / 2e-6, 1.0, 0.25);
  EXPECT_LT(MaxRelativeOverlap(p, o), kOverlapTol);
}

TEST(PhantomPacking, MeasuredDistributionFromCsv) {
  const std::string path = std::string(TOMOSINTER_BINARY_DIR) + "/phantom_psd_test.csv";
  {
    std::ofstream f(path);
    f << "diameter_m,weight\n16e-6,1\n24e-6,3\n";
  }
  SizeDistributionOptions d;
  d.kind = SizeKind::kMeasured;
  d.csv_path = path;
  const SizeSampler sampler(d);
  Rng rng(1);
  int small = 0;
  constexpr int kN = 20000;
  for (int k = 0; k < kN; ++k) {
    const double r = sampler.Sample(rng);
    ASSERT_TRUE(r == 8e-6 || r == 12e-6);
    small += r == 8e-6;
  }
  EXPECT_NEAR(double(small) / kN, 0.25, 5 * std::sqrt(0.25 * 0.75 / kN));
  {
    std::ofstream f(path);
    f << "size\n1\n";
  }
  EXPECT_THROW(SizeSampler{d}, FileError);
  {
    std::ofstream f(path);
    f << "radius\n-1e-6\n";
  }
  EXPECT_THROW(SizeSampler{d}, FileError);
  std::remove(path.c_str());
}

TEST(PhantomPacking, DeterministicForSeedAndThreads) {
  PackingOptions o = SmallPeriodic(0.6);
  o.box_size_m = Vec3::Constant(80e-6);
  o.num_threads = 1;
  const ParticleSet a = GeneratePacking(o);
  o.num_threads = 2;
  const ParticleSet b = GeneratePacking(o);
  ASSERT_EQ(a.size(), b.size());
  for (std::int64_t i = 0; i < a.size(); ++i) ASSERT_EQ(a.position_m[i], b.position_m[i]);
  o.seed = 6;
  o.num_threads = 1;
  const ParticleSet c = GeneratePacking(o);
  EXPECT_NE(a.position_m[0], c.position_m[0]);
}

TEST(PhantomPacking, RejectsBadOptions) {
  PackingOptions o = SmallPeriodic(0.65);
  try {
    GeneratePacking(o);
    FAIL() << "density above random close packing accepted";
  } catch (const OptionError& e) {
    EXPECT_NE(std::string(e.what()).find("0.64"), std::string::npos) << e.what();
  }
  o = SmallPeriodic(0.6);
  o.sizes.mean_radius_m = -1e-6;
  EXPECT_THROW(GeneratePacking(o), OptionError);
  o = SmallPeriodic(0.6);
  o.sizes.kind = SizeKind::kNormal;  // sigma 0
  EXPECT_THROW(GeneratePacking(o), OptionError);
  o = SmallPeriodic(0.6);
  o.box_size_m.y() = 0;
  EXPECT_THROW(GeneratePacking(o), OptionError);
  o = SmallPeriodic(0.6);
  o.container = ContainerKind::kBox;
  o.box_size_m = Vec3::Constant(15e-6);  // smaller than a diameter
  EXPECT_THROW(GeneratePacking(o), OptionError);
  EXPECT_THROW(ParseContainerKind("sphere"), OptionError);
  EXPECT_THROW(ParseSizeKind("bimodal"), OptionError);
  o = SmallPeriodic(0.6);
  o.max_iterations = 3;  // cannot relax: a clear numerical failure
  EXPECT_THROW(GeneratePacking(o), NumericalError);
}

// FCC template centres in [0, nc a]^3: the points a/2 (i, j, l) with i + j + l even.
std::vector<Vec3> TemplateCentres(double a, int nc) {
  std::vector<Vec3> t;
  for (int l = 0; l <= 2 * nc; ++l)
    for (int j = 0; j <= 2 * nc; ++j)
      for (int i = 0; i <= 2 * nc; ++i)
        if ((i + j + l) % 2 == 0) t.push_back(0.5 * a * Vec3(i, j, l));
  return t;
}

TEST(PhantomInverseOpal, ExpectedCountAgainstMonteCarloAndClosedForm) {
  // The kept fraction of ExpectedInverseOpalCount against uniform points in the cube tested by
  // Eq. (9) against the template centres (and, for wholly_in_cube, the face margin R_i), for one
  // and two cells per axis; the centre_in_cube fraction also against the closed form (exclusion
  // spheres minus nearest-neighbour lenses, exact while they overlap only pairwise).
  const double a = std::sqrt(2.0);
  for (const auto& [k, xi, nc] : {std::tuple{10.0, 0.075, 1}, std::tuple{20.0, 0.02, 1},
                                  std::tuple{40.0, 0.0, 1}, std::tuple{6.0, 0.075, 2}}) {
    const std::vector<Vec3> t = TemplateCentres(a, nc);
    InverseOpalOptions o;
    o.template_diameter_m = 1.0;
    o.size_ratio_k = k;
    o.shrink_xi = xi;
    o.cells_per_axis = nc;
    const double r = 0.5 / k, rex = (0.5 + r) * (1 - xi), edge = nc * a;
    Rng rng(11);
    constexpr int kN = 300000;
    int kept_centre = 0, kept_wholly = 0;
    for (int n = 0; n < kN; ++n) {
      const Vec3 p(rng.Uniform(0, edge), rng.Uniform(0, edge), rng.Uniform(0, edge));
      bool free = true;
      for (const Vec3& c : t) free = free && (p - c).squaredNorm() >= rex * rex;
      kept_centre += free ? 1 : 0;
      kept_wholly += free && (p.array() >= r).all() && (p.array() <= edge - r).all() ? 1 : 0;
    }
    for (const auto& [boundary, kept] : {std::pair{OpalSampleBoundary::kCentreInCube, kept_centre},
                                         std::pair{OpalSampleBoundary::kWhollyInCube, kept_wholly}}) {
      o.boundary = boundary;
      const double f = double(kept) / kN, se = std::sqrt(f * (1 - f) / kN);
      EXPECT_NEAR(ExpectedInverseOpalCount(o, 1.0), f, 5 * se)
          << "k = " << k << ", " << OpalSampleBoundaryName(boundary) << ", cells " << nc;
    }
    // 4 lattice points per cell; 6 nearest-neighbour lenses (at distance D_T = 1) per point.
    double excluded = 4.0 * 4.0 / 3.0 * kPi * rex * rex * rex;
    if (2.0 * rex > 1.0) excluded -= 4.0 * 6.0 * kPi * (4.0 * rex + 1.0) * std::pow(2.0 * rex - 1.0, 2) / 12.0;
    const double closed = 1.0 - excluded / (a * a * a);
    o.boundary = OpalSampleBoundary::kCentreInCube;
    EXPECT_NEAR(ExpectedInverseOpalCount(o, 1.0) / closed, 1.0, 1e-4) << "k = " << k;
  }
}

TEST(PhantomInverseOpal, TemplateLatticeAndEq9) {
  InverseOpalOptions o;
  o.num_threads = 1;  // see SmallPeriodic
  o.size_ratio_k = 10;
  o.shrink_xi = InverseOpalOptions::PaperShrinkFactor(10);
  EXPECT_EQ(o.boundary, OpalSampleBoundary::kWhollyInCube);  // the sample's free faces (the default)
  const InverseOpal opal = GenerateInverseOpal(o);
  EXPECT_NEAR(opal.cube_edge_m, std::sqrt(2.0) * 1e-6, 1e-18);
  EXPECT_EQ(opal.templates.size(), 14);  // 8 corners + 6 face centres
  // Touching templates: nearest template distance = D_T.
  double dmin = 1.0;
  for (std::int64_t i = 0; i < opal.templates.size(); ++i)
    for (std::int64_t j = i + 1; j < opal.templates.size(); ++j)
      dmin = std::min(dmin, (opal.templates.position_m[i] - opal.templates.position_m[j]).norm());
  EXPECT_NEAR(dmin, 1e-6, 1e-15);
  // Every kept filler satisfies Eq. (9) with respect to every template and lies wholly in the cube.
  for (std::int64_t i = 0; i < opal.filler.size(); ++i) {
    const Vec3& x = opal.filler.position_m[i];
    const double r = opal.filler.radius_m[i];
    ASSERT_TRUE((x.array() >= r).all() && (x.array() <= opal.cube_edge_m - r).all()) << i;
    for (std::int64_t j = 0; j < opal.templates.size(); ++j)
      ASSERT_GE((x - opal.templates.position_m[j]).norm(), (r + 0.5e-6) * (1 - o.shrink_xi));
  }
  EXPECT_NEAR(opal.fill_summary.density, 0.62, 1e-12);
  EXPECT_LT(opal.fill_summary.max_overlap_rel, kOverlapTol);
  // The count follows the excluded-volume expectation for a homogeneous fill (binomial scatter
  // sqrt(N) ~ 25 at k = 10, less for the fill's short-range order): within 3 %.
  const double expected = ExpectedInverseOpalCount(o, double(opal.num_filled));
  EXPECT_NEAR(double(opal.filler.size()) / expected, 1.0, 0.03)
      << opal.filler.size() << " kept of " << opal.num_filled << ", expected " << expected;
}

TEST(PhantomInverseOpal, WhollyInCubeDropsExactlyTheFillersCrossingAFace) {
  // The same seed gives the same fill, so the two sample boundaries differ only by the fillers that
  // cross a face of the cube.
  InverseOpalOptions o;
  o.num_threads = 1;  // see SmallPeriodic
  o.size_ratio_k = 6;
  o.shrink_xi = 0.075;
  o.boundary = OpalSampleBoundary::kCentreInCube;
  const InverseOpal centre = GenerateInverseOpal(o);
  o.boundary = OpalSampleBoundary::kWhollyInCube;
  const InverseOpal wholly = GenerateInverseOpal(o);
  ASSERT_EQ(centre.num_filled, wholly.num_filled);
  std::int64_t j = 0, crossing = 0;
  for (std::int64_t i = 0; i < centre.filler.size(); ++i) {
    const Vec3& x = centre.filler.position_m[i];
    const double r = centre.filler.radius_m[i];
    const bool inside = (x.array() >= r).all() && (x.array() <= centre.cube_edge_m - r).all();
    if (!inside) {
      ++crossing;
      continue;
    }
    ASSERT_LT(j, wholly.filler.size());
    EXPECT_EQ(wholly.filler.id[j], centre.filler.id[i]);
    EXPECT_EQ(wholly.filler.position_m[j], x);
    ++j;
  }
  EXPECT_EQ(j, wholly.filler.size());
  EXPECT_GT(crossing, 0);
  EXPECT_EQ(ParseOpalSampleBoundary("centre_in_cube"), OpalSampleBoundary::kCentreInCube);
  EXPECT_EQ(ParseOpalSampleBoundary(OpalSampleBoundaryName(OpalSampleBoundary::kWhollyInCube)),
            OpalSampleBoundary::kWhollyInCube);
  EXPECT_THROW(ParseOpalSampleBoundary("walls"), OptionError);
  InverseOpalOptions bad;
  bad.boundary = static_cast<OpalSampleBoundary>(7);
  EXPECT_THROW(ExpectedInverseOpalCount(bad, 1.0), OptionError);
  bad = InverseOpalOptions{};
  bad.shrink_xi = 1.0;
  EXPECT_THROW(GenerateInverseOpal(bad), OptionError);
  bad = InverseOpalOptions{};
  bad.size_ratio_k = 1.5;
  EXPECT_THROW(GenerateInverseOpal(bad), OptionError);
}

}  // namespace
}  // namespace tomosinter::phantom
