// HDF5 volumes: dataset axes (z, y, x) in C order, i.e. x fastest. A bare file means the NeXus default
// plot (root @default -> ... -> NXdata @signal) or else the only 3-D dataset. Voxel size, in order:
// dataset attribute `voxel_size_m` (m); dataset attribute `voxel_size` with a `units` attribute; the
// same on the parent groups; NeXus axes of the NXdata group (@axes names, axis datasets with @units).
#include <algorithm>
#include <cmath>

#include "io/internal/h5_volume.h"

namespace tomosinter::io_internal {
namespace {

double Units(const std::string& u_in) {
  const std::string u = Lower(Trim(u_in));
  if (u == "m" || u == "meter" || u == "metre" || u == "meters" || u == "metres") return 1.0;
  if (u == "mm" || u == "millimeter" || u == "millimetre") return 1e-3;
  if (u == "um" || u == "micron" || u == "microns" || u == "micrometer" || u == "micrometre" || u == "\xc2\xb5m") return 1e-6;
  if (u == "nm" || u == "nanometer" || u == "nanometre") return 1e-9;
  if (u == "cm") return 1e-2;
  return 0.0;
}

std::string Parent(const std::string& path) {
  const auto pos = path.find_last_of('/');
  if (pos == std::string::npos || pos == 0) return "/";
  return path.substr(0, pos);
}

std::string Join(const std::string& group, const std::string& name) {
  if (!name.empty() && name[0] == '/') return name;
  return group == "/" ? "/" + name : group + "/" + name;
}

// Voxel size (m) from attributes of one object; 0 if none.
double VoxelSizeAttributes(hid_t obj, const std::string& where) {
  if (auto v = h5::FindAttributeDouble(obj, "voxel_size_m")) {
    const auto all = h5::ReadAttributeDoubles(obj, "voxel_size_m");
    for (double s : all) {
      if (std::abs(s - all[0]) > 1e-6 * std::abs(all[0])) {
        throw FileError(h5::FileName(obj), where + "@voxel_size_m is not cubic; non-cubic voxels are not supported");
      }
    }
    return *v;
  }
  if (auto v = h5::FindAttributeDouble(obj, "voxel_size")) {
    if (auto u = h5::FindAttributeString(obj, "units")) {
      const double scale = Units(*u);
      if (scale > 0.0) return *v * scale;
    }
  }
  return 0.0;
}

struct AxisGeometry {
  double spacing_m = 0.0;
  double origin_m = 0.0;
};

// Spacing and first value of a NeXus axis dataset with @units; zero spacing if not usable.
AxisGeometry NexusAxis(hid_t group, const std::string& name) {
  AxisGeometry g;
  if (name.empty() || name == "." || h5::KindOf(group, name) != h5::ObjectKind::kDataset) return g;
  h5::Handle d = h5::OpenDataset(group, name);
  const auto units = h5::FindAttributeString(d.get(), "units");
  const double scale = units ? Units(*units) : 0.0;
  if (scale <= 0.0) return g;
  const auto v = h5::ReadArray<double>(group, name);
  if (v.size() < 2) return g;
  g.spacing_m = std::abs(v[1] - v[0]) * scale;
  g.origin_m = v[0] * scale;
  return g;
}

// Follows @default from the root down to an NXdata group with @signal; "" if the chain breaks.
std::string NexusDefault(hid_t file) {
  std::string path = "/";
  for (int depth = 0; depth < 8; ++depth) {
    h5::Handle g = h5::OpenGroup(file, path);
    if (auto signal = h5::FindAttributeString(g.get(), "signal")) {
      const std::string d = Join(path, *signal);
      return h5::KindOf(file, d) == h5::ObjectKind::kDataset ? d : "";
    }
    const auto def = h5::FindAttributeString(g.get(), "default");
    if (!def) return "";
    const std::string next = Join(path, *def);
    const auto kind = h5::KindOf(file, next);
    if (kind == h5::ObjectKind::kDataset) return next;
    if (kind != h5::ObjectKind::kGroup) return "";
    path = next;
  }
  return "";
}

struct Visit {
  std::vector<std::string> datasets_3d;
  std::vector<std::string> nxdata_signals;
};

herr_t VisitObject(hid_t obj, const char* name, const H5O_info_t* info, void* data) {
  auto* v = static_cast<Visit*>(data);
  const std::string path = std::string("/") + name;
  if (info->type == H5O_TYPE_DATASET) {
    h5::Handle d(H5Dopen2(obj, name, H5P_DEFAULT), H5Dclose);
    if (d.valid() && h5::DatasetDims(d.get()).size() == 3) v->datasets_3d.push_back(path);
  } else if (info->type == H5O_TYPE_GROUP && std::string(name) != ".") {
    h5::Handle g(H5Gopen2(obj, name, H5P_DEFAULT), H5Gclose);
    if (g.valid() && h5::FindAttributeString(g.get(), "NX_class").value_or("") == "NXdata") {
      if (auto s = h5::FindAttributeString(g.get(), "signal")) v->nxdata_signals.push_back(Join(path, *s));
    }
  }
  return 0;
}

std::string FindDefaultDataset(hid_t file, const std::string& path) {
  if (std::string d = NexusDefault(file); !d.empty()) return d;
  Visit v;
  H5Ovisit(file, H5_INDEX_NAME, H5_ITER_INC, VisitObject, &v);
  std::vector<std::string> signals3;
  for (const auto& s : v.nxdata_signals) {
    if (std::find(v.datasets_3d.begin(), v.datasets_3d.end(), s) != v.datasets_3d.end()) signals3.push_back(s);
  }
  if (signals3.size() == 1) return signals3[0];
  if (v.datasets_3d.size() == 1) return v.datasets_3d[0];
  if (v.datasets_3d.empty()) throw FileError(path, "HDF5 file has no 3-D dataset; give file.h5:/path/to/dataset");
  std::string list;
  for (std::size_t k = 0; k < v.datasets_3d.size() && k < 6; ++k) list += (k ? ", " : "") + v.datasets_3d[k];
  if (v.datasets_3d.size() > 6) list += ", ...";
  throw FileError(path, "HDF5 file has " + std::to_string(v.datasets_3d.size()) + " 3-D datasets (" + list +
                            "); give file.h5:/path/to/dataset");
}

hid_t MemType(DType t) {
  switch (t) {
    case DType::kUInt8: return H5T_NATIVE_UINT8;
    case DType::kUInt16: return H5T_NATIVE_UINT16;
    case DType::kFloat32: return H5T_NATIVE_FLOAT;
  }
  return H5T_NATIVE_UINT8;
}

}  // namespace

Source ProbeVolumeDataset(hid_t file, const std::string& name) {
  const std::string fname = h5::FileName(file);
  if (h5::KindOf(file, name) != h5::ObjectKind::kDataset) {
    throw FileError(fname, "no dataset '" + name + "' in the file");
  }
  h5::Handle d = h5::OpenDataset(file, name);
  const auto dims = h5::DatasetDims(d.get());
  Source src;
  if (dims.size() == 3) src.info.shape = Shape3{static_cast<std::int64_t>(dims[2]), static_cast<std::int64_t>(dims[1]),
                                               static_cast<std::int64_t>(dims[0])};
  else if (dims.size() == 2) src.info.shape = Shape3{static_cast<std::int64_t>(dims[1]), static_cast<std::int64_t>(dims[0]), 1};
  else throw FileError(fname, "dataset '" + name + "' has rank " + std::to_string(dims.size()) + "; expected 3 (z, y, x) or 2");
  h5::Handle type(H5Dget_type(d.get()), H5Tclose);
  const H5T_class_t cls = H5Tget_class(type.get());
  const std::size_t size = H5Tget_size(type.get());
  if (cls == H5T_INTEGER && H5Tget_sign(type.get()) == H5T_SGN_NONE && size == 1) src.info.dtype = DType::kUInt8;
  else if (cls == H5T_INTEGER && H5Tget_sign(type.get()) == H5T_SGN_NONE && size == 2) src.info.dtype = DType::kUInt16;
  else if (cls == H5T_FLOAT && (size == 4 || size == 8)) src.info.dtype = DType::kFloat32;  // float64 -> float32
  else {
    const std::string kind = cls == H5T_INTEGER ? (H5Tget_sign(type.get()) == H5T_SGN_NONE ? "unsigned int" : "signed int")
                                                : cls == H5T_FLOAT ? "float" : "non-numeric";
    throw FileError(fname, "dataset '" + name + "' is " + std::to_string(8 * size) + "-bit " + kind +
                               "; supported: uint8, uint16, float32 (float64 read as float32)");
  }
  src.info.dataset = name;
  // Voxel size: the dataset, then its parents.
  double vs = VoxelSizeAttributes(d.get(), name);
  if (h5::HasAttribute(d.get(), "origin_m")) {
    const auto o = h5::ReadAttributeDoubles(d.get(), "origin_m");
    if (o.size() == 3) src.info.origin_m = Vec3(o[0], o[1], o[2]);
  }
  for (std::string g = Parent(name); vs <= 0.0; g = Parent(g)) {
    h5::Handle grp = h5::OpenGroup(file, g);
    vs = VoxelSizeAttributes(grp.get(), g);
    if (vs <= 0.0 && h5::HasAttribute(grp.get(), "axes") && g == Parent(name)) {
      const auto axes = h5::ReadAttributeStrings(grp.get(), "axes");
      if (axes.size() == 3) {
        const AxisGeometry z = NexusAxis(grp.get(), axes[0]), y = NexusAxis(grp.get(), axes[1]),
                           x = NexusAxis(grp.get(), axes[2]);
        if (x.spacing_m > 0.0) {
          for (double s : {y.spacing_m, z.spacing_m}) {
            if (s > 0.0 && std::abs(s - x.spacing_m) > 1e-6 * x.spacing_m) {
              throw FileError(fname, g + ": NeXus axes give non-cubic voxels; not supported");
            }
          }
          vs = x.spacing_m;
          src.info.origin_m = Vec3(x.origin_m, y.origin_m, z.origin_m);
        }
      }
    }
    if (g == "/") break;
  }
  if (vs > 0.0) {
    src.info.voxel_size_m = vs;
    src.info.voxel_size_from_file = true;
  }
  return src;
}

void ReadVolumeDataset(hid_t file, const std::string& name, DType dtype, std::int64_t z0, std::int64_t z1,
                       AnyVolume& out) {
  h5::Handle d = h5::OpenDataset(file, name);
  const auto dims = h5::DatasetDims(d.get());
  h5::Handle fspace(H5Dget_space(d.get()), H5Sclose);
  std::vector<hsize_t> start(dims.size(), 0), count(dims);
  if (dims.size() == 3) {
    start[0] = static_cast<hsize_t>(z0);
    count[0] = static_cast<hsize_t>(z1 - z0);
  }
  H5Sselect_hyperslab(fspace.get(), H5S_SELECT_SET, start.data(), nullptr, count.data(), nullptr);
  h5::Handle mspace(H5Screate_simple(static_cast<int>(count.size()), count.data(), nullptr), H5Sclose);
  if (H5Dread(d.get(), MemType(dtype), mspace.get(), fspace.get(), H5P_DEFAULT, VolumeBytes(out)) < 0) {
    throw FileError(h5::FileName(file), "cannot read dataset '" + name + "' slices [" + std::to_string(z0) + ", " +
                                            std::to_string(z1) + ") (truncated or corrupt file?)");
  }
}

void WriteVolumeDataset(hid_t loc, const std::string& name, const AnyVolume& v, int gzip_level,
                        std::int64_t chunk_edge) {
  const Shape3& s = ShapeOfAny(v);
  const DType dtype = DTypeOfAny(v);
  h5::DeleteIfExists(loc, name);
  const hsize_t dims[3] = {static_cast<hsize_t>(s.nz), static_cast<hsize_t>(s.ny), static_cast<hsize_t>(s.nx)};
  const auto c = static_cast<hsize_t>(chunk_edge);
  const hsize_t chunk[3] = {std::min(c, dims[0]), std::min(c, dims[1]), std::min(c, dims[2])};
  h5::Handle space(H5Screate_simple(3, dims, nullptr), H5Sclose);
  h5::Handle dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
  H5Pset_chunk(dcpl.get(), 3, chunk);
  if (gzip_level > 0) {
    if (DTypeSize(dtype) > 1) H5Pset_shuffle(dcpl.get());
    H5Pset_deflate(dcpl.get(), static_cast<unsigned>(gzip_level));
  }
  h5::Handle lcpl(H5Pcreate(H5P_LINK_CREATE), H5Pclose);
  H5Pset_create_intermediate_group(lcpl.get(), 1);
  const hid_t file_type = dtype == DType::kUInt8 ? H5T_STD_U8LE : dtype == DType::kUInt16 ? H5T_STD_U16LE : H5T_IEEE_F32LE;
  h5::Handle d(H5Dcreate2(loc, name.c_str(), file_type, space.get(), lcpl.get(), dcpl.get(), H5P_DEFAULT), H5Dclose);
  if (!d.valid()) throw FileError(h5::FileName(loc), "cannot create dataset '" + name + "'");
  if (H5Dwrite(d.get(), MemType(dtype), H5S_ALL, H5S_ALL, H5P_DEFAULT, VolumeBytes(v)) < 0) {
    throw FileError(h5::FileName(loc), "cannot write dataset '" + name + "' (disk full?)");
  }
  // A volume whose voxel size was never set keeps the default 1.0: not written (unknown).
  if (const double vs = VoxelSizeOfAny(v); vs > 0.0 && vs < 1.0) h5::WriteAttribute(d.get(), "voxel_size_m", vs);
  const Vec3 o = std::visit([](const auto& vol) { return vol.origin_m(); }, v);
  h5::WriteAttribute(d.get(), "origin_m", std::vector<double>{o.x(), o.y(), o.z()});
  h5::WriteAttribute(d.get(), "axis_order", std::string("z,y,x"));
}

Source ProbeHdf5(const std::string& file, const std::string& dataset) {
  const std::lock_guard<std::recursive_mutex> lock(h5::Mutex());
  h5::Handle f = h5::OpenFile(file, false);
  const std::string name = dataset.empty() ? FindDefaultDataset(f.get(), file) : dataset;
  Source src = ProbeVolumeDataset(f.get(), name);
  src.data_file = file;
  return src;
}

void ReadHdf5Slab(const Source& src, std::int64_t z0, std::int64_t z1, AnyVolume& out) {
  const std::lock_guard<std::recursive_mutex> lock(h5::Mutex());
  h5::Handle f = h5::OpenFile(src.info.path, false);
  ReadVolumeDataset(f.get(), src.info.dataset, src.info.dtype, z0, z1, out);
}

void WriteHdf5(const AnyVolume& v, const std::string& file, const std::string& dataset,
               const WriteOptions& options) {
  const std::lock_guard<std::recursive_mutex> lock(h5::Mutex());
  h5::Handle f = options.append && h5::IsHdf5File(file) ? h5::OpenFile(file, true) : h5::CreateFile(file);
  WriteVolumeDataset(f.get(), dataset, v, options.gzip_level, options.chunk_edge);
}

}  // namespace tomosinter::io_internal
