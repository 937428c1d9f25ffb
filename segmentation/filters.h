// Pre-processing pieces of segmentation: histogram and two-phase grey levels, separable Gaussian
// smoothing, closed-pore filling, ring-artefact suppression, ITK denoising. Voxel units throughout.
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "core/volume.h"
#include "segmentation/options.h"

namespace tomosinter {

// Grey-level histogram over [lo, hi] with equal bins; non-finite voxels are skipped.
struct Histogram {
  double lo = 0.0, hi = 1.0;
  std::vector<double> counts;
  double BinWidth() const { return (hi - lo) / static_cast<double>(counts.size()); }
  double BinCentre(std::size_t b) const { return lo + (static_cast<double>(b) + 0.5) * BinWidth(); }
  double Total() const;
};
Histogram ComputeHistogram(const AnyVolume& v, int bins);
// `exclude` (not NaN): voxels of exactly that value are left out (a field-of-view mask).
template <typename T>
Histogram ComputeHistogramOf(const Volume<T>& v, int bins, double exclude = std::numeric_limits<double>::quiet_NaN());

// Otsu threshold (maximum between-class variance), a grey value.
double OtsuThreshold(const Histogram& h);

// Pure-phase grey levels. `threshold` separates the phases (midpoint of the two levels).
struct GreyLevels {
  double pore = 0.0;
  double solid = 1.0;
  double threshold = 0.5;
  double pore_sigma = 0.0;   // noise of the pore peak (0 when unknown)
  double solid_sigma = 0.0;  // noise of the solid peak (0 when unknown)
  std::string method;
};
// otsu: Otsu split, each level at its class's histogram mode (log-parabola refined);
// gaussian2: a Gaussian fitted to each peak over +-1.5 sigma (iterated), levels at the means;
// manual: the given levels. Throws InputError when the histogram has no two phases (constant volume).
GreyLevels EstimateGreyLevels(const Histogram& h, const GreyLevelOptions& options);

// In-place separable Gaussian smoothing (kernel radius ceil(3 sigma), replicated borders), OpenMP.
void GaussianSmooth(VolumeF32& v, double sigma_vox);

// Fills (sets to 1) 6-connected components of zeros in `mask` with fewer than `max_voxels` voxels
// that touch none of the faces marked open (-x, +x, -y, +y, -z, +z). Returns voxels filled.
std::int64_t FillSmallHoles(Volume<std::uint8_t>& mask, std::int64_t max_voxels,
                            const std::array<bool, 6>& open_faces);

// Subtracts the ring profile of each group of slices (see RingOptions). Voxel units.
void SuppressRings(VolumeF32& v, const RingOptions& options);

// Median or Gaussian denoising with ITK (method "none" returns a copy).
VolumeF32 Denoise(const VolumeF32& v, const DenoiseOptions& options);

}  // namespace tomosinter
