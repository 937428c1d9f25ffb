#include "io/internal/h5.h"

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <mutex>

#include "core/error.h"

namespace tomosinter::h5 {
namespace {

[[noreturn]] void Fail(hid_t loc, const std::string& what) { throw FileError(FileName(loc), what); }

Handle Space(hid_t id) { return Handle(id, H5Sclose); }
Handle Type(hid_t id) { return Handle(id, H5Tclose); }

Handle VlenStringType() {
  Handle t = Type(H5Tcopy(H5T_C_S1));
  H5Tset_size(t.get(), H5T_VARIABLE);
  H5Tset_cset(t.get(), H5T_CSET_UTF8);
  return t;
}

Handle CreateAttribute(hid_t obj, const std::string& name, hid_t type, hid_t space) {
  if (H5Aexists(obj, name.c_str()) > 0) H5Adelete(obj, name.c_str());
  Handle a(H5Acreate2(obj, name.c_str(), type, space, H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  if (!a.valid()) Fail(obj, "cannot create attribute '" + name + "'");
  return a;
}

Handle OpenAttribute(hid_t obj, const std::string& name) {
  Handle a(H5Aopen(obj, name.c_str(), H5P_DEFAULT), H5Aclose);
  if (!a.valid()) Fail(obj, "missing attribute '" + name + "'");
  return a;
}

hsize_t NumElements(hid_t space) {
  const hssize_t n = H5Sget_simple_extent_npoints(space);
  return n < 0 ? 0 : static_cast<hsize_t>(n);
}

// Reads strings (fixed or variable length) from an attribute or dataset.
template <typename ReadFn>
std::vector<std::string> ReadStrings(hid_t file_type, hsize_t n, ReadFn read) {
  std::vector<std::string> out;
  if (H5Tget_class(file_type) != H5T_STRING) return out;
  if (H5Tis_variable_str(file_type) > 0) {
    Handle mem = VlenStringType();
    std::vector<char*> ptrs(n, nullptr);
    if (n > 0 && read(mem.get(), ptrs.data()) < 0) return out;
    for (char* p : ptrs) {
      out.emplace_back(p != nullptr ? p : "");
      std::free(p);  // NOLINT: HDF5 allocated with malloc
    }
  } else {
    const std::size_t len = H5Tget_size(file_type);
    Handle mem = Type(H5Tcopy(H5T_C_S1));
    H5Tset_size(mem.get(), len);
    std::vector<char> buf(n * len + 1, '\0');
    if (n > 0 && read(mem.get(), buf.data()) < 0) return out;
    for (hsize_t i = 0; i < n; ++i) {
      std::string s(buf.data() + i * len, len);
      s.erase(std::find(s.begin(), s.end(), '\0'), s.end());
      while (!s.empty() && s.back() == ' ') s.pop_back();
      out.push_back(s);
    }
  }
  return out;
}

}  // namespace

std::recursive_mutex& Mutex() {
  static std::recursive_mutex m;
  return m;
}

void Init() {
  static std::once_flag once;
  std::call_once(once, [] {
    H5open();
    H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr);
  });
}

std::string FileName(hid_t loc) {
  const ssize_t n = H5Fget_name(loc, nullptr, 0);
  if (n <= 0) return "<hdf5>";
  std::string s(static_cast<std::size_t>(n) + 1, '\0');
  H5Fget_name(loc, s.data(), s.size());
  s.resize(static_cast<std::size_t>(n));
  return s;
}

bool IsHdf5File(const std::string& path) {
  Init();
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) return false;
  return H5Fis_hdf5(path.c_str()) > 0;
}

Handle OpenFile(const std::string& path, bool writable) {
  Init();
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw FileError(path, "no such file");
  if (!std::filesystem::is_regular_file(path, ec)) throw FileError(path, "not a regular file");
  if (std::filesystem::file_size(path, ec) == 0) throw FileError(path, "empty file");
  if (H5Fis_hdf5(path.c_str()) <= 0) throw FileError(path, "not an HDF5 file");
  Handle f(H5Fopen(path.c_str(), writable ? H5F_ACC_RDWR : H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  if (!f.valid()) throw FileError(path, writable ? "cannot open HDF5 file for writing" : "cannot open HDF5 file");
  return f;
}

Handle CreateFile(const std::string& path) {
  Init();
  Handle f(H5Fcreate(path.c_str(), H5F_ACC_TRUNC, H5P_DEFAULT, H5P_DEFAULT), H5Fclose);
  if (!f.valid()) throw FileError(path, "cannot create HDF5 file");
  return f;
}

ObjectKind KindOf(hid_t loc, const std::string& path) {
  if (path.empty() || path == "/") return ObjectKind::kGroup;
  // Check link by link: H5Lexists requires every intermediate link to exist.
  const bool absolute = path[0] == '/';
  std::string prefix;
  std::size_t pos = absolute ? 1 : 0;
  while (pos < path.size()) {
    std::size_t next = path.find('/', pos);
    if (next == std::string::npos) next = path.size();
    if (next > pos) {
      if (absolute || !prefix.empty()) prefix += "/";
      prefix += path.substr(pos, next - pos);
      if (H5Lexists(loc, prefix.c_str(), H5P_DEFAULT) <= 0) return ObjectKind::kNone;
      if (H5Oexists_by_name(loc, prefix.c_str(), H5P_DEFAULT) <= 0) return ObjectKind::kNone;
    }
    pos = next + 1;
  }
  H5O_info_t info;
  if (H5Oget_info_by_name(loc, path.c_str(), &info, H5P_DEFAULT) < 0) return ObjectKind::kNone;
  if (info.type == H5O_TYPE_GROUP) return ObjectKind::kGroup;
  if (info.type == H5O_TYPE_DATASET) return ObjectKind::kDataset;
  return ObjectKind::kOther;
}

bool Exists(hid_t loc, const std::string& path) { return KindOf(loc, path) != ObjectKind::kNone; }

Handle OpenGroup(hid_t loc, const std::string& path) {
  if (KindOf(loc, path) != ObjectKind::kGroup) Fail(loc, "no group '" + path + "'");
  Handle g(H5Gopen2(loc, path.c_str(), H5P_DEFAULT), H5Gclose);
  if (!g.valid()) Fail(loc, "cannot open group '" + path + "'");
  return g;
}

Handle RequireGroup(hid_t loc, const std::string& path) {
  const ObjectKind kind = KindOf(loc, path);
  if (kind == ObjectKind::kGroup) return OpenGroup(loc, path);
  if (kind != ObjectKind::kNone) Fail(loc, "'" + path + "' exists and is not a group");
  Handle lcpl(H5Pcreate(H5P_LINK_CREATE), H5Pclose);
  H5Pset_create_intermediate_group(lcpl.get(), 1);
  Handle g(H5Gcreate2(loc, path.c_str(), lcpl.get(), H5P_DEFAULT, H5P_DEFAULT), H5Gclose);
  if (!g.valid()) Fail(loc, "cannot create group '" + path + "'");
  return g;
}

Handle OpenDataset(hid_t loc, const std::string& path) {
  if (KindOf(loc, path) != ObjectKind::kDataset) Fail(loc, "no dataset '" + path + "'");
  Handle d(H5Dopen2(loc, path.c_str(), H5P_DEFAULT), H5Dclose);
  if (!d.valid()) Fail(loc, "cannot open dataset '" + path + "'");
  return d;
}

void DeleteIfExists(hid_t loc, const std::string& path) {
  if (H5Lexists(loc, path.c_str(), H5P_DEFAULT) > 0) H5Ldelete(loc, path.c_str(), H5P_DEFAULT);
}

std::vector<std::string> Children(hid_t group) {
  std::vector<std::string> names;
  auto cb = [](hid_t, const char* name, const H5L_info_t*, void* data) -> herr_t {
    static_cast<std::vector<std::string>*>(data)->emplace_back(name);
    return 0;
  };
  hsize_t idx = 0;
  H5Literate(group, H5_INDEX_NAME, H5_ITER_INC, &idx, cb, &names);
  std::sort(names.begin(), names.end());
  return names;
}

bool HasAttribute(hid_t obj, const std::string& name) { return H5Aexists(obj, name.c_str()) > 0; }

void WriteAttribute(hid_t obj, const std::string& name, double value) {
  WriteAttribute(obj, name, std::vector<double>{value});
}

void WriteAttribute(hid_t obj, const std::string& name, std::int64_t value) {
  Handle space = Space(H5Screate(H5S_SCALAR));
  Handle a = CreateAttribute(obj, name, H5T_STD_I64LE, space.get());
  H5Awrite(a.get(), H5T_NATIVE_INT64, &value);
}

void WriteAttribute(hid_t obj, const std::string& name, const std::string& value) {
  Handle type = VlenStringType();
  Handle space = Space(H5Screate(H5S_SCALAR));
  Handle a = CreateAttribute(obj, name, type.get(), space.get());
  const char* p = value.c_str();
  H5Awrite(a.get(), type.get(), &p);
}

void WriteAttribute(hid_t obj, const std::string& name, const std::vector<double>& values) {
  const hsize_t n = values.size();
  Handle space = Space(n == 1 ? H5Screate(H5S_SCALAR) : H5Screate_simple(1, &n, nullptr));
  Handle a = CreateAttribute(obj, name, H5T_IEEE_F64LE, space.get());
  if (n > 0) H5Awrite(a.get(), H5T_NATIVE_DOUBLE, values.data());
}

void WriteAttribute(hid_t obj, const std::string& name, const std::vector<std::int64_t>& values) {
  const hsize_t n = values.size();
  Handle space = Space(H5Screate_simple(1, &n, nullptr));
  Handle a = CreateAttribute(obj, name, H5T_STD_I64LE, space.get());
  if (n > 0) H5Awrite(a.get(), H5T_NATIVE_INT64, values.data());
}

void WriteAttribute(hid_t obj, const std::string& name, const std::vector<std::string>& values) {
  Handle type = VlenStringType();
  const hsize_t n = values.size();
  Handle space = Space(H5Screate_simple(1, &n, nullptr));
  Handle a = CreateAttribute(obj, name, type.get(), space.get());
  std::vector<const char*> ptrs;
  for (const auto& s : values) ptrs.push_back(s.c_str());
  if (n > 0) H5Awrite(a.get(), type.get(), ptrs.data());
}

std::vector<double> ReadAttributeDoubles(hid_t obj, const std::string& name) {
  Handle a = OpenAttribute(obj, name);
  Handle type = Type(H5Aget_type(a.get()));
  const H5T_class_t cls = H5Tget_class(type.get());
  if (cls != H5T_INTEGER && cls != H5T_FLOAT) Fail(obj, "attribute '" + name + "' is not numeric");
  Handle space = Space(H5Aget_space(a.get()));
  std::vector<double> v(NumElements(space.get()));
  if (!v.empty() && H5Aread(a.get(), H5T_NATIVE_DOUBLE, v.data()) < 0) {
    Fail(obj, "cannot read attribute '" + name + "'");
  }
  return v;
}

std::vector<std::string> ReadAttributeStrings(hid_t obj, const std::string& name) {
  Handle a = OpenAttribute(obj, name);
  Handle type = Type(H5Aget_type(a.get()));
  if (H5Tget_class(type.get()) != H5T_STRING) Fail(obj, "attribute '" + name + "' is not a string");
  Handle space = Space(H5Aget_space(a.get()));
  return ReadStrings(type.get(), NumElements(space.get()),
                     [&](hid_t mem, void* buf) { return H5Aread(a.get(), mem, buf); });
}

double ReadAttributeDouble(hid_t obj, const std::string& name) {
  const auto v = ReadAttributeDoubles(obj, name);
  if (v.size() != 1) Fail(obj, "attribute '" + name + "' is not a scalar");
  return v[0];
}

std::int64_t ReadAttributeInt(hid_t obj, const std::string& name) {
  Handle a = OpenAttribute(obj, name);
  Handle space = Space(H5Aget_space(a.get()));
  if (NumElements(space.get()) != 1) Fail(obj, "attribute '" + name + "' is not a scalar");
  Handle type = Type(H5Aget_type(a.get()));
  if (H5Tget_class(type.get()) != H5T_INTEGER) Fail(obj, "attribute '" + name + "' is not an integer");
  std::int64_t v = 0;
  if (H5Aread(a.get(), H5T_NATIVE_INT64, &v) < 0) Fail(obj, "cannot read attribute '" + name + "'");
  return v;
}

std::string ReadAttributeString(hid_t obj, const std::string& name) {
  const auto v = ReadAttributeStrings(obj, name);
  if (v.size() != 1) Fail(obj, "attribute '" + name + "' is not a single string");
  return v[0];
}

std::optional<double> FindAttributeDouble(hid_t obj, const std::string& name) {
  if (!HasAttribute(obj, name)) return std::nullopt;
  Handle a(H5Aopen(obj, name.c_str(), H5P_DEFAULT), H5Aclose);
  Handle type = Type(H5Aget_type(a.get()));
  const H5T_class_t cls = H5Tget_class(type.get());
  if (cls != H5T_INTEGER && cls != H5T_FLOAT) return std::nullopt;
  const auto v = ReadAttributeDoubles(obj, name);
  if (v.empty()) return std::nullopt;
  return v[0];
}

std::optional<std::string> FindAttributeString(hid_t obj, const std::string& name) {
  if (!HasAttribute(obj, name)) return std::nullopt;
  Handle a(H5Aopen(obj, name.c_str(), H5P_DEFAULT), H5Aclose);
  Handle type = Type(H5Aget_type(a.get()));
  if (H5Tget_class(type.get()) != H5T_STRING) return std::nullopt;
  const auto v = ReadAttributeStrings(obj, name);
  if (v.empty()) return std::nullopt;
  return v[0];
}

template <> hid_t NativeType<std::int8_t>() { return H5T_NATIVE_INT8; }
template <> hid_t NativeType<std::uint8_t>() { return H5T_NATIVE_UINT8; }
template <> hid_t NativeType<std::int16_t>() { return H5T_NATIVE_INT16; }
template <> hid_t NativeType<std::uint16_t>() { return H5T_NATIVE_UINT16; }
template <> hid_t NativeType<std::int32_t>() { return H5T_NATIVE_INT32; }
template <> hid_t NativeType<std::uint32_t>() { return H5T_NATIVE_UINT32; }
template <> hid_t NativeType<std::int64_t>() { return H5T_NATIVE_INT64; }
template <> hid_t NativeType<std::uint64_t>() { return H5T_NATIVE_UINT64; }
template <> hid_t NativeType<float>() { return H5T_NATIVE_FLOAT; }
template <> hid_t NativeType<double>() { return H5T_NATIVE_DOUBLE; }

std::vector<hsize_t> DatasetDims(hid_t dataset) {
  Handle space = Space(H5Dget_space(dataset));
  const int rank = H5Sget_simple_extent_ndims(space.get());
  std::vector<hsize_t> dims(rank > 0 ? static_cast<std::size_t>(rank) : 0);
  if (rank > 0) H5Sget_simple_extent_dims(space.get(), dims.data(), nullptr);
  return dims;
}

template <typename T>
void WriteArray(hid_t loc, const std::string& name, const std::vector<T>& data,
                const std::vector<hsize_t>& dims, int gzip_level) {
  hsize_t n = 1;
  for (hsize_t d : dims) n *= d;
  if (n != data.size()) Fail(loc, "internal: dataset '" + name + "' shape does not match its data");
  DeleteIfExists(loc, name);
  Handle space = Space(H5Screate_simple(static_cast<int>(dims.size()), dims.data(), nullptr));
  Handle dcpl(H5Pcreate(H5P_DATASET_CREATE), H5Pclose);
  if (gzip_level > 0 && n > 0) {
    std::vector<hsize_t> chunk(dims);
    // Chunks of at most ~64k elements along the first axis.
    hsize_t row = 1;
    for (std::size_t k = 1; k < dims.size(); ++k) row *= dims[k];
    chunk[0] = std::max<hsize_t>(1, std::min<hsize_t>(dims[0], 65536 / std::max<hsize_t>(row, 1)));
    H5Pset_chunk(dcpl.get(), static_cast<int>(chunk.size()), chunk.data());
    H5Pset_shuffle(dcpl.get());
    H5Pset_deflate(dcpl.get(), static_cast<unsigned>(gzip_level));
  }
  Handle lcpl(H5Pcreate(H5P_LINK_CREATE), H5Pclose);
  H5Pset_create_intermediate_group(lcpl.get(), 1);
  Handle d(H5Dcreate2(loc, name.c_str(), NativeType<T>(), space.get(), lcpl.get(), dcpl.get(), H5P_DEFAULT),
           H5Dclose);
  if (!d.valid()) Fail(loc, "cannot create dataset '" + name + "'");
  if (n > 0 && H5Dwrite(d.get(), NativeType<T>(), H5S_ALL, H5S_ALL, H5P_DEFAULT, data.data()) < 0) {
    Fail(loc, "cannot write dataset '" + name + "'");
  }
}

template <typename T>
std::vector<T> ReadArray(hid_t loc, const std::string& name, std::vector<hsize_t>* dims) {
  Handle d = OpenDataset(loc, name);
  Handle type = Type(H5Dget_type(d.get()));
  const H5T_class_t cls = H5Tget_class(type.get());
  if (cls != H5T_INTEGER && cls != H5T_FLOAT) Fail(loc, "dataset '" + name + "' is not numeric");
  const auto shape = DatasetDims(d.get());
  hsize_t n = 1;
  for (hsize_t s : shape) n *= s;
  std::vector<T> out(n);
  if (n > 0 && H5Dread(d.get(), NativeType<T>(), H5S_ALL, H5S_ALL, H5P_DEFAULT, out.data()) < 0) {
    Fail(loc, "cannot read dataset '" + name + "'");
  }
  if (dims != nullptr) *dims = shape;
  return out;
}

#define TOMOSINTER_H5_INSTANTIATE(T)                                                              \
  template void WriteArray<T>(hid_t, const std::string&, const std::vector<T>&,                 \
                              const std::vector<hsize_t>&, int);                                \
  template std::vector<T> ReadArray<T>(hid_t, const std::string&, std::vector<hsize_t>*);
TOMOSINTER_H5_INSTANTIATE(std::uint8_t)
TOMOSINTER_H5_INSTANTIATE(std::uint16_t)
TOMOSINTER_H5_INSTANTIATE(std::int32_t)
TOMOSINTER_H5_INSTANTIATE(std::uint32_t)
TOMOSINTER_H5_INSTANTIATE(std::int64_t)
TOMOSINTER_H5_INSTANTIATE(float)
TOMOSINTER_H5_INSTANTIATE(double)
#undef TOMOSINTER_H5_INSTANTIATE

void WriteStringDataset(hid_t loc, const std::string& name, const std::string& text) {
  DeleteIfExists(loc, name);
  Handle type = VlenStringType();
  Handle space = Space(H5Screate(H5S_SCALAR));
  Handle lcpl(H5Pcreate(H5P_LINK_CREATE), H5Pclose);
  H5Pset_create_intermediate_group(lcpl.get(), 1);
  Handle d(H5Dcreate2(loc, name.c_str(), type.get(), space.get(), lcpl.get(), H5P_DEFAULT, H5P_DEFAULT),
           H5Dclose);
  if (!d.valid()) Fail(loc, "cannot create dataset '" + name + "'");
  const char* p = text.c_str();
  H5Dwrite(d.get(), type.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, &p);
}

std::vector<std::string> ReadStringArray(hid_t loc, const std::string& name) {
  Handle d = OpenDataset(loc, name);
  Handle type = Type(H5Dget_type(d.get()));
  if (H5Tget_class(type.get()) != H5T_STRING) Fail(loc, "dataset '" + name + "' is not a string");
  Handle space = Space(H5Dget_space(d.get()));
  return ReadStrings(type.get(), NumElements(space.get()), [&](hid_t mem, void* buf) {
    return H5Dread(d.get(), mem, H5S_ALL, H5S_ALL, H5P_DEFAULT, buf);
  });
}

std::string ReadStringDataset(hid_t loc, const std::string& name) {
  const auto v = ReadStringArray(loc, name);
  if (v.size() != 1) Fail(loc, "dataset '" + name + "' is not a single string");
  return v[0];
}

void WriteStringArray(hid_t loc, const std::string& name, const std::vector<std::string>& values) {
  DeleteIfExists(loc, name);
  Handle type = VlenStringType();
  const hsize_t n = values.size();
  Handle space = Space(H5Screate_simple(1, &n, nullptr));
  Handle lcpl(H5Pcreate(H5P_LINK_CREATE), H5Pclose);
  H5Pset_create_intermediate_group(lcpl.get(), 1);
  Handle d(H5Dcreate2(loc, name.c_str(), type.get(), space.get(), lcpl.get(), H5P_DEFAULT, H5P_DEFAULT),
           H5Dclose);
  if (!d.valid()) Fail(loc, "cannot create dataset '" + name + "'");
  std::vector<const char*> ptrs;
  for (const auto& s : values) ptrs.push_back(s.c_str());
  if (n > 0) H5Dwrite(d.get(), type.get(), H5S_ALL, H5S_ALL, H5P_DEFAULT, ptrs.data());
}

}  // namespace tomosinter::h5
