#include <cmath>
#include <sstream>

#include "core/error.h"
#include "pipeline/scene_options.h"

namespace tomosinter::pipeline {

namespace {

// Emits TOML `key = value` lines.
class TomlWriter {
 public:
  void Section(const std::string& name) { os_ << "\n[" << name << "]\n"; }
  void Put(const std::string& k, double v) {
    os_.precision(17);
    os_ << k << " = " << v << (v == static_cast<double>(static_cast<long long>(v)) && std::abs(v) < 1e15 ? ".0" : "") << "\n";
  }
  void Put(const std::string& k, std::int64_t v) { os_ << k << " = " << v << "\n"; }
  void Put(const std::string& k, int v) { os_ << k << " = " << v << "\n"; }
  void Put(const std::string& k, bool v) { os_ << k << " = " << (v ? "true" : "false") << "\n"; }
  void Put(const std::string& k, const std::string& v) { os_ << k << " = \"" << v << "\"\n"; }
  void Put(const std::string& k, const std::array<std::int64_t, 3>& v) {
    os_ << k << " = [" << v[0] << ", " << v[1] << ", " << v[2] << "]\n";
  }
  std::string str() const { return os_.str(); }

 private:
  std::ostringstream os_;
};

}  // namespace

void ReadSegmentationOptions(OptionReader& s, SegmentationOptions* o) {
  s.Get("threads", &o->threads);
  {
    auto& t = s.Table("crop");
    t.Get("enabled", &o->crop.enabled);
    t.GetInt3("lo", o->crop.lo.data());
    t.GetInt3("hi", o->crop.hi.data());
  }
  {
    auto& t = s.Table("denoise");
    t.Get("method", &o->denoise.method);
    t.Get("sigma_vox", &o->denoise.sigma_vox);
    t.Get("median_radius_vox", &o->denoise.median_radius_vox);
  }
  {
    auto& t = s.Table("rings");
    t.Get("enabled", &o->rings.enabled);
    t.Get("centre_x_vox", &o->rings.centre_x_vox);
    t.Get("centre_y_vox", &o->rings.centre_y_vox);
    t.Get("median_width_vox", &o->rings.median_width_vox);
    t.Get("slices_per_group", &o->rings.slices_per_group);
  }
  {
    auto& t = s.Table("grey");
    t.Get("method", &o->grey.method);
    t.Get("pore_grey", &o->grey.pore_grey);
    t.Get("solid_grey", &o->grey.solid_grey);
    t.Get("polarity", &o->grey.polarity);
    t.Get("histogram_bins", &o->grey.histogram_bins);
    t.Get("refine_from_spheres", &o->grey.refine_from_spheres);
    t.Get("replace_non_finite", &o->grey.replace_non_finite);
  }
  {
    auto& t = s.Table("candidates");
    t.Get("smoothing_sigma_vox", &o->candidates.smoothing_sigma_vox);
    t.Get("max_hole_voxels", &o->candidates.max_hole_voxels);
    t.Get("min_radius_vox", &o->candidates.min_radius_vox);
    t.Get("max_radius_vox", &o->candidates.max_radius_vox);
    t.Get("suppression_fraction", &o->candidates.suppression_fraction);
    t.Get("binning", &o->candidates.binning);
  }
  {
    auto& t = s.Table("refine");
    auto& r = o->refine;
    t.Get("num_directions", &r.num_directions);
    t.Get("min_directions", &r.min_directions);
    t.Get("max_directions", &r.max_directions);
    t.Get("max_start_directions", &r.max_start_directions);
    t.Get("interpolation", &r.interpolation);
    t.Get("iterations", &r.iterations);
    t.Get("step_vox", &r.step_vox);
    t.Get("profile_sigma_vox", &r.profile_sigma_vox);
    t.Get("neighbour_margin", &r.neighbour_margin);
    t.Get("min_edge_strength", &r.min_edge_strength);
    t.Get("robust_loss", &r.robust_loss);
    t.Get("robust_k", &r.robust_k);
    t.Get("psf_sigma_vox", &r.psf_sigma_vox);
    t.Get("correct_curvature_bias", &r.correct_curvature_bias);
    t.Get("voxel_fit", &r.voxel_fit);
    t.Get("model_neighbours", &r.model_neighbours);
    t.Get("max_residual_vox", &r.max_residual_vox);
    t.Get("min_profile_fraction", &r.min_profile_fraction);
    t.Get("markers_per_particle", &r.markers_per_particle);
    t.Get("model_markers", &r.model_markers);
    t.Get("redo_shift_vox", &r.redo_shift_vox);
  }
  {
    auto& t = s.Table("contacts");
    auto& c = o->contacts;
    t.Get("search_gap_vox", &c.search_gap_vox);
    t.Get("ambiguous_gap_vox", &c.ambiguous_gap_vox);
    t.Get("neck_shape", &c.neck_shape);
    t.Get("min_neck_radius_vox", &c.min_neck_radius_vox);
    t.Get("gap_sigma_floor_vox", &c.gap_sigma_floor_vox);
    t.Get("solid_fraction_min", &c.solid_fraction_min);
  }
  {
    auto& t = s.Table("measure");
    auto& m = o->measure;
    t.GetInt3("roi_lo", m.roi_lo.data());
    t.GetInt3("roi_hi", m.roi_hi.data());
    t.Get("interior_border_factor", &m.interior_border_factor);
    t.Get("particle_density_spacing_vox", &m.particle_density_spacing_vox);
  }
  {
    auto& t = s.Table("slabs");
    t.Get("slab_slices", &o->slabs.slab_slices);
    t.Get("memory_budget_bytes", &o->slabs.memory_budget_bytes);
  }
}

std::string SegmentationOptionsToml(const SegmentationOptions& o) {
  TomlWriter w;
  w.Section("segmentation");
  w.Put("threads", o.threads);
  w.Section("segmentation.crop");
  w.Put("enabled", o.crop.enabled);
  w.Put("lo", o.crop.lo);
  w.Put("hi", o.crop.hi);
  w.Section("segmentation.denoise");
  w.Put("method", o.denoise.method);
  w.Put("sigma_vox", o.denoise.sigma_vox);
  w.Put("median_radius_vox", o.denoise.median_radius_vox);
  w.Section("segmentation.rings");
  w.Put("enabled", o.rings.enabled);
  w.Put("centre_x_vox", o.rings.centre_x_vox);
  w.Put("centre_y_vox", o.rings.centre_y_vox);
  w.Put("median_width_vox", o.rings.median_width_vox);
  w.Put("slices_per_group", o.rings.slices_per_group);
  w.Section("segmentation.grey");
  w.Put("method", o.grey.method);
  w.Put("pore_grey", o.grey.pore_grey);
  w.Put("solid_grey", o.grey.solid_grey);
  w.Put("polarity", o.grey.polarity);
  w.Put("histogram_bins", o.grey.histogram_bins);
  w.Put("refine_from_spheres", o.grey.refine_from_spheres);
  w.Put("replace_non_finite", o.grey.replace_non_finite);
  w.Section("segmentation.candidates");
  w.Put("smoothing_sigma_vox", o.candidates.smoothing_sigma_vox);
  w.Put("max_hole_voxels", o.candidates.max_hole_voxels);
  w.Put("min_radius_vox", o.candidates.min_radius_vox);
  w.Put("max_radius_vox", o.candidates.max_radius_vox);
  w.Put("suppression_fraction", o.candidates.suppression_fraction);
  w.Put("binning", o.candidates.binning);
  const auto& r = o.refine;
  w.Section("segmentation.refine");
  w.Put("num_directions", r.num_directions);
  w.Put("min_directions", r.min_directions);
  w.Put("max_directions", r.max_directions);
  w.Put("max_start_directions", r.max_start_directions);
  w.Put("interpolation", r.interpolation);
  w.Put("iterations", r.iterations);
  w.Put("step_vox", r.step_vox);
  w.Put("profile_sigma_vox", r.profile_sigma_vox);
  w.Put("neighbour_margin", r.neighbour_margin);
  w.Put("min_edge_strength", r.min_edge_strength);
  w.Put("robust_loss", r.robust_loss);
  w.Put("robust_k", r.robust_k);
  w.Put("psf_sigma_vox", r.psf_sigma_vox);
  w.Put("correct_curvature_bias", r.correct_curvature_bias);
  w.Put("voxel_fit", r.voxel_fit);
  w.Put("model_neighbours", r.model_neighbours);
  w.Put("max_residual_vox", r.max_residual_vox);
  w.Put("min_profile_fraction", r.min_profile_fraction);
  w.Put("markers_per_particle", r.markers_per_particle);
  w.Put("model_markers", r.model_markers);
  w.Put("redo_shift_vox", r.redo_shift_vox);
  w.Section("segmentation.contacts");
  w.Put("search_gap_vox", o.contacts.search_gap_vox);
  w.Put("ambiguous_gap_vox", o.contacts.ambiguous_gap_vox);
  w.Put("neck_shape", o.contacts.neck_shape);
  w.Put("min_neck_radius_vox", o.contacts.min_neck_radius_vox);
  w.Put("gap_sigma_floor_vox", o.contacts.gap_sigma_floor_vox);
  w.Put("solid_fraction_min", o.contacts.solid_fraction_min);
  w.Section("segmentation.measure");
  w.Put("roi_lo", o.measure.roi_lo);
  w.Put("roi_hi", o.measure.roi_hi);
  w.Put("interior_border_factor", o.measure.interior_border_factor);
  w.Put("particle_density_spacing_vox", o.measure.particle_density_spacing_vox);
  w.Section("segmentation.slabs");
  w.Put("slab_slices", o.slabs.slab_slices);
  w.Put("memory_budget_bytes", o.slabs.memory_budget_bytes);
  return w.str();
}

}  // namespace tomosinter::pipeline
