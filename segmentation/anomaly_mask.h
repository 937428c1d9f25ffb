// The anomaly masks of the voxel fit (VoxelFit, voxel_fit.h): neck zones, patches that hold a
// marker hole, an unmodelled contact or an artefact, and the holes found. Internal to segmentation/.
#pragma once

#include <cstdint>
#include <vector>

#include "segmentation/hole_model.h"
#include "segmentation/voxel_fit.h"
#include "segmentation/voxel_model.h"

namespace tomosinter::refine_detail {

// Flags the shell voxels where the sphere-plus-neighbours model cannot hold, found from the residuals
// (data - model) of the current fit p.
// 1. Neck zones: per neighbour k, the residuals binned by s (0.5 voxel bins; s <= 0 is the lens,
//    counted twice by the sum of balls; a neck's fillet is solid the model lacks, at small s). The
//    zone is s below the upper edge of the last bin whose mean differs from 0 by more than 4
//    standard errors, plus sigma for the blurred tail under the detection limit. A neighbour
//    without lens or neck leaves every bin at noise level and costs no voxel; the zone grows with
//    the actual neck (no assumed neck size, no fixed distance).
// 2. Patches: cube-map cells of about max(2, 2 sigma) voxels on the sphere (the blurred footprint
//    of a marker hole); each cell's residual sum, less the smooth part fitted over all cells
//    (monopole and dipole: the radius and centre errors of p), in units of its noise; a cell beyond
//    4 robust sigmas of these (a marker hole, an unmodelled contact, an artefact: Tukey weights
//    reject only its core, its blurred halo stays inside the cut-off and pulls the centre) is
//    removed with its half-diagonal plus 2 sigma + 0.5 voxel (the halo). Nothing is removed when
//    more than a tenth of the cells are outliers (the model itself is wrong there).
// With modelled holes (`deficit`: their blurred solid per voxel, `modelled`: their directions), the
// residuals are those of the model with the holes, and the modelled holes count as found in step 3.
// `prior_holes` null: the expected holes of step 3 are removed; else their cells' directions are
// returned there (to be modelled) and their voxels kept.
std::vector<char> MaskAnomalies(const std::vector<ShellVoxel>& vox, const std::vector<std::int16_t>& zone_of,
                                const std::vector<float>& zone_s, int num_nb, const Vec7& p, const BallTable& table,
                                double sigma, double s_lo, double s_max, int expected_holes, std::vector<double>& buf,
                                const std::vector<float>* deficit, const std::vector<Vec3>& modelled,
                                std::vector<Vec3>* prior_holes, std::vector<FoundHole>* report);

}  // namespace tomosinter::refine_detail
