#include "io/xdmf.h"

#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "io/internal/h5.h"
#include "io/store.h"

namespace tomosinter {
namespace {

std::string Escape(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '&': out += "&amp;"; break;
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  }
  return out;
}

struct ColumnType {
  const char* number_type;
  int precision;
};

ColumnType TypeOf(hid_t dataset) {
  h5::Handle t(H5Dget_type(dataset), H5Tclose);
  const int size = static_cast<int>(H5Tget_size(t.get()));
  if (H5Tget_class(t.get()) == H5T_FLOAT) return {"Float", size};
  return {H5Tget_sign(t.get()) == H5T_SGN_NONE ? "UInt" : "Int", size};
}

class Writer {
 public:
  Writer(hid_t file, std::string h5_ref, std::string connectivity_ref)
      : file_(file), ref_(std::move(h5_ref)), connectivity_ref_(std::move(connectivity_ref)) {}

  // Point counts for which the connectivity file needs a 0..n-1 index dataset.
  const std::set<hsize_t>& counts() const { return counts_; }

  std::string DataItem(const std::string& path, hsize_t n) const {
    h5::Handle d = h5::OpenDataset(file_, path);
    const ColumnType t = TypeOf(d.get());
    std::ostringstream os;
    os << "<DataItem Dimensions=\"" << n << "\" NumberType=\"" << t.number_type << "\" Precision=\"" << t.precision
       << "\" Format=\"HDF\">" << Escape(ref_) << ":" << Escape(path) << "</DataItem>";
    return os.str();
  }

  // One Polyvertex grid for the particle group at `particles` (skipped when empty).
  void Grid(std::ostream& os, const std::string& name, double time_s, const std::string& particles) {
    if (h5::KindOf(file_, particles + "/x") != h5::ObjectKind::kDataset) return;
    h5::Handle x = h5::OpenDataset(file_, particles + "/x");
    const auto dims = h5::DatasetDims(x.get());
    if (dims.size() != 1 || dims[0] == 0) return;
    const hsize_t n = dims[0];
    const std::string in = "        ";
    os << "      <Grid Name=\"" << Escape(name) << "\" GridType=\"Uniform\">\n";
    os << in << "<Time Value=\"" << time_s << "\"/>\n";
    // Explicit connectivity (0..n-1 from the sidecar file): readers differ on implicit Polyvertex.
    counts_.insert(n);
    os << in << "<Topology TopologyType=\"Polyvertex\" NumberOfElements=\"" << n << "\" NodesPerElement=\"1\">\n"
       << in << "  <DataItem Dimensions=\"" << n << "\" NumberType=\"Int\" Precision=\"8\" Format=\"HDF\">"
       << Escape(connectivity_ref_) << ":/polyvertex_" << n << "</DataItem>\n"
       << in << "</Topology>\n";
    os << in << "<Geometry GeometryType=\"X_Y_Z\">\n";
    for (const char* c : {"x", "y", "z"}) os << in << "  " << DataItem(particles + "/" + c, n) << "\n";
    os << in << "</Geometry>\n";
    h5::Handle g = h5::OpenGroup(file_, particles);
    for (const auto& column : h5::Children(g.get())) {
      if (column == "x" || column == "y" || column == "z") continue;
      const std::string p = particles + "/" + column;
      if (h5::KindOf(file_, p) != h5::ObjectKind::kDataset) continue;
      h5::Handle d = h5::OpenDataset(file_, p);
      const auto cd = h5::DatasetDims(d.get());
      if (cd.size() != 1 || cd[0] != n) continue;
      os << in << "<Attribute Name=\"" << Escape(column) << "\" AttributeType=\"Scalar\" Center=\"Node\">\n"
         << in << "  " << DataItem(p, n) << "\n" << in << "</Attribute>\n";
    }
    os << "      </Grid>\n";
  }

  // A temporal collection over groups base/prefix_NNNN (particles under `sub`).
  void Series(std::ostream& os, const std::string& name, const std::string& base, const std::string& sub) {
    if (h5::KindOf(file_, base) != h5::ObjectKind::kGroup) return;
    std::ostringstream body;
    body.precision(12);
    for (const auto& child : h5::Children(h5::OpenGroup(file_, base).get())) {
      const std::string g = base + "/" + child;
      if (h5::KindOf(file_, g) != h5::ObjectKind::kGroup) continue;
      h5::Handle grp = h5::OpenGroup(file_, g);
      const double t = h5::FindAttributeDouble(grp.get(), "time_s").value_or(0.0);
      Grid(body, child, t, g + sub);
    }
    if (body.str().empty()) return;
    os << "    <Grid Name=\"" << Escape(name) << "\" GridType=\"Collection\" CollectionType=\"Temporal\">\n"
       << body.str() << "    </Grid>\n";
  }

 private:
  hid_t file_;
  std::string ref_;
  std::string connectivity_ref_;
  std::set<hsize_t> counts_;
};

}  // namespace

void WriteXdmf(const std::string& store_path, const std::string& xdmf_path) {
  {
    ExperimentStore check = ExperimentStore::Open(store_path);  // refuses non-stores with a clear message
  }
  h5::Handle f = h5::OpenFile(store_path, false);
  namespace fs = std::filesystem;
  std::error_code ec;
  const fs::path dir = fs::absolute(xdmf_path, ec).parent_path();
  fs::path ref = fs::relative(fs::absolute(store_path, ec), dir, ec);
  if (ec || ref.empty()) ref = fs::absolute(store_path, ec);
  const std::string connectivity_path = fs::path(xdmf_path).replace_extension(".connectivity.h5").string();
  Writer w(f.get(), ref.string(), fs::path(connectivity_path).filename().string());
  std::ostringstream os;
  os << "<?xml version=\"1.0\" encoding=\"utf-8\"?>\n"
     << "<Xdmf xmlns:xi=\"http://www.w3.org/2001/XInclude\" Version=\"3.0\">\n  <Domain>\n";
  w.Series(os, "scans", "/scans", "/particles");
  w.Series(os, "truth", "/truth/scans", "/particles");
  if (h5::KindOf(f.get(), "/simulations") == h5::ObjectKind::kGroup) {
    for (const auto& sim : h5::Children(h5::OpenGroup(f.get(), "/simulations").get())) {
      w.Series(os, "simulation " + sim, "/simulations/" + sim + "/frames", "/particles");
    }
  }
  os << "  </Domain>\n</Xdmf>\n";
  {
    h5::Handle c = h5::CreateFile(connectivity_path);
    for (const hsize_t n : w.counts()) {
      std::vector<std::int64_t> index(n);
      for (hsize_t k = 0; k < n; ++k) index[k] = static_cast<std::int64_t>(k);
      h5::WriteArray(c.get(), "polyvertex_" + std::to_string(n), index, n >= 4096 ? 4 : 0);
    }
  }
  std::ofstream out(xdmf_path, std::ios::trunc);
  if (!out) throw FileError(xdmf_path, "cannot create file");
  out << os.str();
  out.close();
  if (!out) throw FileError(xdmf_path, "write failed");
}

}  // namespace tomosinter
