// Starts and checks for spheres cut by the volume's faces (RefineSpheres, refine.cc): starts beyond
// the face along its normal, a start from the visible solid, and the sphere's share inside the
// volume. Internal to segmentation: only refine.cc (and its tests) include it.
#pragma once

#include <utility>
#include <vector>

#include "core/types.h"
#include "core/volume.h"
#include "segmentation/candidates.h"
#include "segmentation/sampler.h"
#include "segmentation/voxel_fit.h"

namespace tomosinter::refine_detail {

// Starts for a sphere cut by the volume's faces whose centre may lie outside (a particle at the
// edge of the field of view). Its distance maximum sits inside, near the face, with the radius of
// the largest ball the visible part holds: up to ~0.5 R from the centre and ~0.5 R short, beyond
// the voxel fit's reach from that start. The candidate's ball fixes the sphere's far side along the
// faces' outward normal n (p = c - r n, at D = r + the gap to the nearest cut face); a sphere whose
// centre lies t R beyond that face has R = D / (1 - t). Returns (centre, radius) for t = 0.1, 0.25,
// 0.4; empty where the candidate's ball does not come within 1.5 voxels of any face.
std::vector<std::pair<Vec3, double>> FaceStarts(const Candidate& cd, const double extent[3]);

// A start for a sphere cut by the faces from the solid it shows: the voxels of solid fraction >= 0.5
// connected (6-neighbours) to the candidate's centre, within 2 r + 2 of it and outside every
// neighbour's sphere. Their centroid fixes the centre across the cut faces (exactly, by symmetry, for
// one face; the distance maximum there can be pulled several voxels sideways by a fat neck), and
// along each axis the cut moves the centroid inwards by the known moment of the slab of a ball that
// lies inside: for a trial radius the centre coordinate whose visible part has that centroid is
// found per axis, and the radius is the one whose visible volume (product of the axes' shares, as
// InsideShare) matches the component's (*component: its voxels). Returns false where the
// candidate's centre is not solid or the component is under a radius-3 ball. An independent 128^3
// render (PSF 1.5, noise-free) lost two spheres with their centre 0.4-1.1 voxel inside a face: their
// distance maxima lay 5.3-6.3 voxels off, out of reach of FaceStarts' line along the face normal.
template <typename T>
bool VisibleSolidStart(const Sampler<T>& smp, const Volume<T>& v, const Candidate& cd, const std::vector<Neighbour>& nb,
                       Vec3* centre, double* radius, std::vector<Vec3>* component);

// Share of a sphere's volume inside the volume's extent, as the product over the axes of the caps'
// shares (exact for one cut face, a close estimate for edges and corners).
double InsideShare(const Vec3& c, double r, const double extent[3]);

// Whether the sphere (c, r) crosses the volume's faces (its bounding box leaves the voxel extent).
template <typename T>
bool CrossesFaces(const Volume<T>& v, const Vec3& c, double r) {
  const Vec3 lo = c - Vec3::Constant(r), hi = c + Vec3::Constant(r);
  return lo.x() < -0.5 || lo.y() < -0.5 || lo.z() < -0.5 || hi.x() > v.nx() - 0.5 || hi.y() > v.ny() - 0.5 ||
         hi.z() > v.nz() - 0.5;
}

}  // namespace tomosinter::refine_detail
