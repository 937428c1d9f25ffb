// The two-sphere link model of the neck measurement (MeasureContacts, necks.h): the fillet of a
// sinter neck, the in-plane blur of a disc, the predicted in-disc masses of the axial bins along a
// link, and the fits on them, the waist alone (FitNeckRadius) or the separated against the connected
// model (CompareNeckAndGap). Voxel units; no volume access (tested on synthetic bins,
// tests/segmentation/necks_model_test.cc).
#pragma once

#include <vector>

namespace tomosinter {

// Radius profile of a sinter neck's concave fillet (a torus, the classic two-sphere neck geometry of
// the sintering models, PHYSICS.md): in the (t, r) plane of the link (t from c_i), a circle of radius
// rho centred at (z_t, a + rho) tangent to both sphere profiles; between its tangent points the solid
// reaches r(t) = a + rho - sqrt(rho^2 - (t - z_t)^2), narrowest (a) at t = z_t. valid = false when
// no fillet exists (a <= the intersection-circle radius of overlapping spheres, or a >= min radius).
struct NeckFilletProfile {
  NeckFilletProfile(double r_i, double r_j, double distance, double a);
  // Fillet radius at t, or 0 outside the fillet's span (or when invalid).
  double Radius(double t) const;
  bool valid = false;
  double a = 0.0, rho = 0.0, z_t = 0.0, t_lo = 0.0, t_hi = 0.0;
};

// In-disc mass T(r) (r = k dr, k = 0..) of a disc of radius r blurred in its plane by a 2-D Gaussian
// sigma and integrated over a concentric disc of radius `disc` (Rice CDF integrated).
std::vector<double> DiscBlurTable(double disc, double sigma, double r_max, double dr);

// Neck radius from plane integrals (see above); exposed for tests. `plane_offsets` are positions
// along the link from c_i, `areas` the integrated solid fraction of each disc of radius `disc`;
// `tables[p]` = DiscBlurTable(disc_p, sigma, >= max radius, dr) for the cylinder radius disc_p of
// plane p (<= `disc`); `bin` the axial bin width (0 = planes). `axial_var` (optional, per plane):
// the variance of the bin's voxel positions along the link about its offset (then the voxels' mean
// position), which replaces the box of width `bin`.
double FitNeckRadius(double r_i, double r_j, double distance, double sigma_vox, double disc,
                     const std::vector<double>& plane_offsets, const std::vector<double>& areas,
                     const std::vector<const std::vector<double>*>& tables, double dr, double bin,
                     const std::vector<double>* axial_var = nullptr);

// Model comparison on the link (see MeasureContacts): the separated model (two spheres, surface gap
// g >= 0) and the connected one (fillet of waist a, or overlapping spheres), both with the pair's
// position along the link and centre distance free (the fitted spheres' errors, up to 1 voxel),
// fitted to the bins' areas with weights 1 / variances. distance_sigma > 0: the fitted spheres'
// surface gap is a measurement too, with that 1-sigma error, and a change e of the centre distance
// costs (e / distance_sigma)^2 in both models (0: no such term, e free within +-1 voxel). evidence = 2 ln B (BIC: the chi-square
// difference, scaled by the connected fit's reduced chi-square when above 1, less ln(bins) for the
// waist); > 0 favours the connected model. The lens fit (lens_radius_vox, chi2_lens) lets the caller
// weigh a fillet against a lens (necks.h, WeighNeckShapes).
struct LinkModelComparison {
  double chi2_gap = 0.0, chi2_neck = 0.0;
  double gap_vox = 0.0;          // fitted surface gap of the separated model (>= 0)
  double neck_radius_vox = 0.0;  // waist of the connected model: max(a, intersection circle)
  double neck_gap_vox = 0.0;     // surface gap of the connected model's spheres (< 0 overlapping)
  // The connected model without a fillet (a = 0: a plain lens of overlapping spheres, the nuisance
  // refitted): its waist (the intersection circle; 0 when its spheres do not overlap) and chi-square.
  // The same as the connected model's where its best fit has no fillet, or without fit_lens.
  double lens_radius_vox = 0.0;
  double chi2_lens = 0.0;
  double chi2_scale = 1.0;       // the connected fit's reduced chi-square when above 1 (else 1)
  double evidence = 0.0;
  int num_bins = 0;
};
LinkModelComparison CompareNeckAndGap(double r_i, double r_j, double distance, double sigma_vox, double disc,
                                      const std::vector<double>& plane_offsets, const std::vector<double>& areas,
                                      const std::vector<double>& variances,
                                      const std::vector<const std::vector<double>*>& tables, double dr, double bin,
                                      const std::vector<double>* axial_var = nullptr, double distance_sigma = 0.0,
                                      bool fit_lens = false);

}  // namespace tomosinter
