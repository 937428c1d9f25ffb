#include "phantom/render.h"

#include <omp.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

#include "core/error.h"
#include "phantom/rng.h"
#include "phantom/solid.h"

namespace tomosinter::phantom {
namespace {

constexpr std::int64_t kTile = 8;   // binning tile edge, voxels
constexpr std::int64_t kBlock = 4;  // second classification level inside a tile, voxels

struct ThreadScope {
  explicit ThreadScope(int n) : saved(omp_get_max_threads()) {
    if (n > 0) omp_set_num_threads(n);
  }
  ~ThreadScope() { omp_set_num_threads(saved); }
  int saved;
};

std::int64_t FloorDiv(std::int64_t a, std::int64_t b) {
  return a >= 0 ? a / b : -((-a + b - 1) / b);
}

}  // namespace

NoiseKind ParseNoiseKind(const std::string& name) {
  if (name == "none") return NoiseKind::kNone;
  if (name == "gaussian") return NoiseKind::kGaussian;
  if (name == "poisson") return NoiseKind::kPoisson;
  throw OptionError("noise = " + name + ". Violated constraint: one of none, gaussian, poisson");
}

std::string NoiseKindName(NoiseKind k) {
  switch (k) {
    case NoiseKind::kNone: return "none";
    case NoiseKind::kGaussian: return "gaussian";
    case NoiseKind::kPoisson: return "poisson";
  }
  return "none";
}

void ImagingOptions::Check() const {
  CheckOption(std::isfinite(pore_grey), "ImagingOptions::pore_grey", pore_grey, "finite");
  CheckOption(std::isfinite(solid_grey) && solid_grey != pore_grey, "ImagingOptions::solid_grey",
              solid_grey, "finite and != pore_grey");
  CheckOption(psf_sigma_vox >= 0.0 && psf_sigma_vox <= 20.0, "ImagingOptions::psf_sigma_vox",
              psf_sigma_vox, "0 <= sigma <= 20 voxels");
  CheckOption(snr > 0.0, "ImagingOptions::snr", snr, "> 0");
  CheckOption(photons_per_unit > 0.0, "ImagingOptions::photons_per_unit", photons_per_unit, "> 0");
  CheckOption(ring_amplitude >= 0.0, "ImagingOptions::ring_amplitude", ring_amplitude, ">= 0");
  CheckOption(num_rings >= 0, "ImagingOptions::num_rings", num_rings, ">= 0");
  CheckOption(ring_width_vox > 0.0, "ImagingOptions::ring_width_vox", ring_width_vox, "> 0");
  CheckOption(capillary_inner_radius_m >= 0.0, "ImagingOptions::capillary_inner_radius_m",
              capillary_inner_radius_m, ">= 0");
  CheckOption(capillary_inner_radius_m == 0.0 ||
                  capillary_outer_radius_m > capillary_inner_radius_m,
              "ImagingOptions::capillary_outer_radius_m", capillary_outer_radius_m,
              "> capillary_inner_radius_m when a capillary is drawn");
}

void RenderOptions::Check() const {
  CheckOption(shape.nx >= 1 && shape.ny >= 1 && shape.nz >= 1, "RenderOptions::shape",
              shape.ToString(), "every extent >= 1");
  CheckOption(voxel_size_m > 0.0 && voxel_size_m < 1.0, "RenderOptions::voxel_size_m",
              voxel_size_m, "0 < voxel size < 1 m");
  CheckOption(origin_m.allFinite(), "RenderOptions::origin_m", origin_m.transpose(), "finite");
  CheckOption(max_depth >= 0 && max_depth <= 6, "RenderOptions::max_depth", max_depth, "0..6");
  CheckOption(voxel_tolerance > 0.0, "RenderOptions::voxel_tolerance", voxel_tolerance, "> 0");
  CheckOption(num_threads >= 0, "RenderOptions::num_threads", num_threads, ">= 0");
  if (apply_imaging) imaging.Check();
}

void OutputOptions::Check() const {
  CheckOption(std::isfinite(offset), "OutputOptions::offset", offset, "finite");
  CheckOption(std::isfinite(scale) && scale != 0.0, "OutputOptions::scale", scale,
              "finite and != 0");
}

VolumeF32 RenderScan(const ParticleSet& particles, const ContactSet& contacts,
                     const MarkerSet& markers, const RenderOptions& o) {
  o.Check();
  PhantomSolid::Options so;
  so.origin_m = o.origin_m;
  so.unit_m = o.voxel_size_m;
  so.necks = o.render_necks;
  so.markers = o.render_markers;
  const PhantomSolid solid(particles, contacts, markers, so);

  VolumeF32 vol(o.shape, 0.0f, o.voxel_size_m);
  vol.set_origin_m(o.origin_m);
  const std::int64_t tx = (o.shape.nx + kTile - 1) / kTile, ty = (o.shape.ny + kTile - 1) / kTile,
                     tz = (o.shape.nz + kTile - 1) / kTile;
  const std::int64_t num_tiles = tx * ty * tz;

  // Bin objects into tiles (CSR, object order kept: deterministic).
  auto tile_range = [&](const FrameBox& b, std::int64_t lo[3], std::int64_t hi[3]) {
    const std::int64_t n[3] = {tx, ty, tz};
    for (int a = 0; a < 3; ++a) {
      // Tile t covers voxel centres kTile*t .. kTile*t+kTile-1, i.e. [kTile*t - 0.5, ...+kTile-0.5].
      lo[a] = std::max<std::int64_t>(0, FloorDiv(static_cast<std::int64_t>(std::floor(b.lo[a] + 0.5)), kTile));
      hi[a] = std::min<std::int64_t>(n[a] - 1, FloorDiv(static_cast<std::int64_t>(std::floor(b.hi[a] + 0.5)), kTile));
    }
  };
  std::vector<std::int64_t> offsets(num_tiles + 1, 0);
  for (std::int32_t k = 0; k < solid.num_objects(); ++k) {
    std::int64_t lo[3], hi[3];
    tile_range(solid.bounds(k), lo, hi);
    for (std::int64_t z = lo[2]; z <= hi[2]; ++z)
      for (std::int64_t y = lo[1]; y <= hi[1]; ++y)
        for (std::int64_t x = lo[0]; x <= hi[0]; ++x) ++offsets[x + tx * (y + ty * z) + 1];
  }
  for (std::int64_t t = 0; t < num_tiles; ++t) offsets[t + 1] += offsets[t];
  std::vector<std::int32_t> items(offsets.back());
  {
    std::vector<std::int64_t> fill(offsets.begin(), offsets.end() - 1);
    for (std::int32_t k = 0; k < solid.num_objects(); ++k) {
      std::int64_t lo[3], hi[3];
      tile_range(solid.bounds(k), lo, hi);
      for (std::int64_t z = lo[2]; z <= hi[2]; ++z)
        for (std::int64_t y = lo[1]; y <= hi[1]; ++y)
          for (std::int64_t x = lo[0]; x <= hi[0]; ++x) items[fill[x + tx * (y + ty * z)]++] = k;
    }
  }

  const int max_depth = o.max_depth;
  float* data = vol.data();
  {
    ThreadScope threads(o.num_threads);
#pragma omp parallel
    {
      std::vector<std::int32_t> tile_cand, block_cand;
#pragma omp for schedule(dynamic, 4)
      for (std::int64_t t = 0; t < num_tiles; ++t) {
        const std::int64_t b0 = offsets[t], b1 = offsets[t + 1];
        if (b0 == b1) continue;
        const std::int64_t ix = t % tx, iy = (t / tx) % ty, iz = t / (tx * ty);
        const std::int64_t x0 = ix * kTile, y0 = iy * kTile, z0 = iz * kTile;
        const std::int64_t x1 = std::min(x0 + kTile, o.shape.nx), y1 = std::min(y0 + kTile, o.shape.ny),
                           z1 = std::min(z0 + kTile, o.shape.nz);
        // Tile as a cell: centre and half diagonal of its voxel extent.
        const Vec3 tc(0.5 * (x0 + x1 - 1), 0.5 * (y0 + y1 - 1), 0.5 * (z0 + z1 - 1));
        const double reach = 0.5 * std::sqrt(double((x1 - x0) * (x1 - x0) + (y1 - y0) * (y1 - y0) +
                                                     (z1 - z0) * (z1 - z0)));
        tile_cand.clear();
        bool full = false;
        for (std::int64_t b = b0; b < b1 && !full; ++b) {
          const double phi = solid.Evaluate(items[b], tc).phi;
          if (phi <= -reach) full = true;
          else if (phi < reach) tile_cand.push_back(items[b]);
        }
        if (full) {
          for (std::int64_t z = z0; z < z1; ++z)
            for (std::int64_t y = y0; y < y1; ++y)
              std::fill(data + vol.Index(x0, y, z), data + vol.Index(x1 - 1, y, z) + 1, 1.0f);
          continue;
        }
        if (tile_cand.empty()) continue;
        // Second level: blocks of kBlock^3 voxels classified with the tile's candidates.
        for (std::int64_t bz = z0; bz < z1; bz += kBlock)
          for (std::int64_t by = y0; by < y1; by += kBlock)
            for (std::int64_t bx = x0; bx < x1; bx += kBlock) {
              const std::int64_t ex = std::min(bx + kBlock, x1), ey = std::min(by + kBlock, y1),
                                 ez = std::min(bz + kBlock, z1);
              const Vec3 bc(0.5 * (bx + ex - 1), 0.5 * (by + ey - 1), 0.5 * (bz + ez - 1));
              const double breach = 0.5 * std::sqrt(double((ex - bx) * (ex - bx) + (ey - by) * (ey - by) +
                                                          (ez - bz) * (ez - bz)));
              block_cand.clear();
              bool block_full = false;
              for (std::int32_t k : tile_cand) {
                const double phi = solid.Evaluate(k, bc).phi;
                if (phi <= -breach) { block_full = true; break; }
                if (phi < breach) block_cand.push_back(k);
              }
              if (block_full) {
                for (std::int64_t z = bz; z < ez; ++z)
                  for (std::int64_t y = by; y < ey; ++y)
                    std::fill(data + vol.Index(bx, y, z), data + vol.Index(ex - 1, y, z) + 1, 1.0f);
                continue;
              }
              if (block_cand.empty()) continue;
              for (std::int64_t z = bz; z < ez; ++z)
                for (std::int64_t y = by; y < ey; ++y)
                  for (std::int64_t x = bx; x < ex; ++x) {
                    const double f = solid.CellFraction(Vec3(double(x), double(y), double(z)), 1.0,
                                                        block_cand, max_depth, o.voxel_tolerance);
                    data[vol.Index(x, y, z)] = static_cast<float>(f);
                  }
            }
      }
    }
  }
  if (o.apply_imaging) ApplyImaging(o.imaging, vol);
  return vol;
}

}  // namespace tomosinter::phantom
