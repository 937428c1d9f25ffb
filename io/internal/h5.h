// Private HDF5 helpers of the io library: RAII handles, attributes, simple datasets. Included by io's
// .cc files only; never by a public header (HDF5 types must not leak out of io).
#pragma once

#include <hdf5.h>

#include <cstdint>
#include <mutex>
#include <optional>
#include <string>
#include <utility>
#include <vector>

namespace tomosinter::h5 {

// Serialises HDF5 calls of the volume reader/writer: Debian's HDF5 is built without thread safety,
// so concurrent ReadVolumeRegion calls (e.g. from OpenMP slab loops) must not enter it at once.
std::recursive_mutex& Mutex();

// Turns off HDF5's automatic error printing (libraries never print). Idempotent, thread-safe.
void Init();

// Owning hid_t with its close function; move-only.
class Handle {
 public:
  using Closer = herr_t (*)(hid_t);
  Handle() = default;
  Handle(hid_t id, Closer closer) : id_(id), closer_(closer) {}
  Handle(const Handle&) = delete;
  Handle& operator=(const Handle&) = delete;
  Handle(Handle&& o) noexcept : id_(std::exchange(o.id_, -1)), closer_(o.closer_) {}
  Handle& operator=(Handle&& o) noexcept {
    if (this != &o) {
      Reset();
      id_ = std::exchange(o.id_, -1);
      closer_ = o.closer_;
    }
    return *this;
  }
  ~Handle() { Reset(); }
  void Reset() {
    if (id_ >= 0 && closer_ != nullptr) closer_(id_);
    id_ = -1;
  }
  hid_t get() const { return id_; }
  bool valid() const { return id_ >= 0; }

 private:
  hid_t id_ = -1;
  Closer closer_ = nullptr;
};

// Name of the file that `loc` belongs to (for error messages).
std::string FileName(hid_t loc);

// True if `path` is an existing HDF5 file.
bool IsHdf5File(const std::string& path);
// Opens an existing file; throws FileError naming the path when missing or not HDF5.
Handle OpenFile(const std::string& path, bool writable);
// Creates (truncates) a file; throws FileError.
Handle CreateFile(const std::string& path);

enum class ObjectKind { kNone, kGroup, kDataset, kOther };
// Kind of the object at `path` (relative to loc or absolute); kNone if any link on the way is missing
// or dangling.
ObjectKind KindOf(hid_t loc, const std::string& path);
bool Exists(hid_t loc, const std::string& path);
Handle OpenGroup(hid_t loc, const std::string& path);   // throws FileError if missing
Handle RequireGroup(hid_t loc, const std::string& path);  // creates it and its parents if needed
Handle OpenDataset(hid_t loc, const std::string& path);  // throws FileError if missing
void DeleteIfExists(hid_t loc, const std::string& path);
// Names of the direct children of a group, sorted by name.
std::vector<std::string> Children(hid_t group);

// Attributes (on a group or dataset). Numeric reads convert from any numeric stored type; string reads
// accept fixed and variable-length strings. Writing replaces an existing attribute.
bool HasAttribute(hid_t obj, const std::string& name);
void WriteAttribute(hid_t obj, const std::string& name, double value);
void WriteAttribute(hid_t obj, const std::string& name, std::int64_t value);
void WriteAttribute(hid_t obj, const std::string& name, const std::string& value);
void WriteAttribute(hid_t obj, const std::string& name, const std::vector<double>& values);
void WriteAttribute(hid_t obj, const std::string& name, const std::vector<std::int64_t>& values);
void WriteAttribute(hid_t obj, const std::string& name, const std::vector<std::string>& values);
std::vector<double> ReadAttributeDoubles(hid_t obj, const std::string& name);
std::vector<std::string> ReadAttributeStrings(hid_t obj, const std::string& name);
double ReadAttributeDouble(hid_t obj, const std::string& name);
std::int64_t ReadAttributeInt(hid_t obj, const std::string& name);
std::string ReadAttributeString(hid_t obj, const std::string& name);
std::optional<double> FindAttributeDouble(hid_t obj, const std::string& name);
std::optional<std::string> FindAttributeString(hid_t obj, const std::string& name);

// Native HDF5 memory type of a C++ scalar type.
template <typename T>
hid_t NativeType();

// Writes an array dataset (replacing an existing one) of shape `dims` (row-major, last fastest);
// gzip level 1..9 compresses (chunked), 0 writes contiguous. Empty arrays are allowed.
template <typename T>
void WriteArray(hid_t loc, const std::string& name, const std::vector<T>& data,
                const std::vector<hsize_t>& dims, int gzip_level = 0);
template <typename T>
void WriteArray(hid_t loc, const std::string& name, const std::vector<T>& data, int gzip_level = 0) {
  WriteArray(loc, name, data, {static_cast<hsize_t>(data.size())}, gzip_level);
}
// Reads a whole dataset converted to T; `dims` (if given) receives its shape.
template <typename T>
std::vector<T> ReadArray(hid_t loc, const std::string& name, std::vector<hsize_t>* dims = nullptr);
// Shape of a dataset.
std::vector<hsize_t> DatasetDims(hid_t dataset);

// Scalar variable-length UTF-8 string dataset (e.g. TOML text); 1-D arrays of strings.
void WriteStringDataset(hid_t loc, const std::string& name, const std::string& text);
std::string ReadStringDataset(hid_t loc, const std::string& name);
void WriteStringArray(hid_t loc, const std::string& name, const std::vector<std::string>& values);
std::vector<std::string> ReadStringArray(hid_t loc, const std::string& name);

}  // namespace tomosinter::h5
