// XDMF index of a store (well-formed XML, every DataItem names an existing dataset of the stated size),
// the store read back by Python's h5py, and DescribeFile summaries.
#include <hdf5.h>

#include <cstdlib>
#include <fstream>
#include <regex>

#include "io/describe.h"
#include "io/store.h"
#include "io/xdmf.h"
#include "io_test_util.h"
#include "store_factory.h"

namespace tomosinter {
namespace {

using testing::RandomScan;
using testing::TempDir;

std::string ReadText(const std::string& path) {
  std::ifstream in(path);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// Minimal well-formedness check: balanced, properly nested tags with quoted attributes.
::testing::AssertionResult WellFormedXml(const std::string& xml) {
  std::vector<std::string> stack;
  std::size_t pos = 0;
  const std::regex attr_re(R"(^\s*[A-Za-z_:][-A-Za-z0-9_:.]*\s*=\s*"[^"<&]*(&(amp|lt|gt|quot);[^"<&]*)*")");
  while ((pos = xml.find('<', pos)) != std::string::npos) {
    const std::size_t end = xml.find('>', pos);
    if (end == std::string::npos) return ::testing::AssertionFailure() << "unclosed tag at " << pos;
    std::string tag = xml.substr(pos + 1, end - pos - 1);
    pos = end + 1;
    if (tag[0] == '?') continue;
    if (tag[0] == '/') {
      if (stack.empty() || stack.back() != tag.substr(1)) return ::testing::AssertionFailure() << "mismatched </" << tag.substr(1) << ">";
      stack.pop_back();
      continue;
    }
    const bool self_closing = tag.back() == '/';
    if (self_closing) tag.pop_back();
    const std::size_t name_end = tag.find_first_of(" \t\n");
    const std::string name = tag.substr(0, name_end);
    std::string rest = name_end == std::string::npos ? "" : tag.substr(name_end);
    std::smatch m;
    while (!rest.empty() && rest.find_first_not_of(" \t\n") != std::string::npos) {
      if (!std::regex_search(rest, m, attr_re)) return ::testing::AssertionFailure() << "bad attributes in <" << name << ">: " << rest;
      rest = m.suffix();
    }
    if (!self_closing) stack.push_back(name);
  }
  if (!stack.empty()) return ::testing::AssertionFailure() << "unclosed <" << stack.back() << ">";
  return ::testing::AssertionSuccess();
}

std::string MakeStore(const TempDir& dir) {
  const std::string path = dir / "exp.h5";
  ExperimentStore s = ExperimentStore::Create(path, {"xdmf test", "", "", {}});
  for (int k = 0; k < 3; ++k) s.WriteScan(k, RandomScan(k, 8 + k, 40 + k));
  s.WriteTruthScan(0, RandomScan(0, 9, 50));
  for (int k = 0; k < 2; ++k) {
    SimulationFrame f{10.0 * k, testing::RandomParticles(6, 60 + k, false), {}};
    s.WriteSimulationFrame("run_a", k, f);
  }
  s.WriteSimulationFrame("empty_run", 0, SimulationFrame{});
  s.WriteCurve(Curve{"relative_density", "1", {0, 600, 1200}, {0.6, 0.62, 0.65}, {}});
  s.WriteSimulationCurve("run_a", Curve{"relative_density", "1", {0, 10}, {0.6, 0.61}, {0.01, 0.02}});
  Tracks t;
  t.num_scans = 3;
  t.track_id = {0, 1};
  t.particle_id = {1000, 1000, 1000, 1007, 1007, kInvalidParticleId};
  t.rotation_deg = {0, 1, 2, 0, 3, std::nan("")};
  s.WriteTracks(t);
  s.WriteStageOptions("segment", "[segment]\nthreshold = 0.5\n");
  CalibrationResult cal;
  cal.parameter_names = {"delta_b_D_b0"};
  cal.values = {9.5e-13};
  cal.covariance = {1e-26};
  s.WriteCalibration("gb", cal);
  s.Close();
  return path;
}

TEST(IoXdmf, WellFormedAndReferencesExistingDatasets) {
  TempDir dir;
  const std::string store = MakeStore(dir);
  const std::string xdmf = dir / "exp.xdmf";
  WriteXdmf(store, xdmf);
  const std::string xml = ReadText(xdmf);
  EXPECT_TRUE(WellFormedXml(xml)) << xml;
  EXPECT_NE(xml.find("Version=\"3.0\""), std::string::npos);
  // Three series with data (scans, truth, run_a); the empty run is skipped.
  EXPECT_EQ(std::count(xml.begin(), xml.end(), '\n') > 0, true);
  std::size_t collections = 0;
  for (std::size_t p = 0; (p = xml.find("CollectionType=\"Temporal\"", p)) != std::string::npos; ++p) ++collections;
  EXPECT_EQ(collections, 3u);
  EXPECT_EQ(xml.find("empty_run"), std::string::npos);
  std::size_t polyvertex = 0;
  for (std::size_t p = 0; (p = xml.find("Polyvertex", p)) != std::string::npos; ++p) ++polyvertex;
  EXPECT_EQ(polyvertex, 3u + 1u + 2u);
  // Every DataItem: "<file>:<dataset>" relative to the XDMF folder, dataset exists with that length.
  const std::regex item_re(R"re(<DataItem Dimensions="(\d+)" NumberType="(\w+)" Precision="(\d)" Format="HDF">([^<:]+):([^<]+)</DataItem>)re");
  std::size_t items = 0, connectivity_items = 0;
  for (auto it = std::sregex_iterator(xml.begin(), xml.end(), item_re); it != std::sregex_iterator(); ++it, ++items) {
    const std::string file = dir / (*it)[4].str();
    ASSERT_TRUE(std::filesystem::exists(file)) << file;
    hid_t f = H5Fopen(file.c_str(), H5F_ACC_RDONLY, H5P_DEFAULT);
    ASSERT_GE(f, 0);
    const std::string dataset = (*it)[5].str();
    hid_t d = H5Dopen2(f, dataset.c_str(), H5P_DEFAULT);
    ASSERT_GE(d, 0) << dataset;
    hid_t sp = H5Dget_space(d);
    hsize_t n = 0;
    ASSERT_EQ(H5Sget_simple_extent_ndims(sp), 1);
    H5Sget_simple_extent_dims(sp, &n, nullptr);
    EXPECT_EQ(std::to_string(n), (*it)[1].str()) << dataset;
    hid_t ty = H5Dget_type(d);
    EXPECT_EQ(std::to_string(H5Tget_size(ty)), (*it)[3].str()) << dataset;
    EXPECT_EQ(H5Tget_class(ty) == H5T_FLOAT, (*it)[2].str() == "Float") << dataset;
    if (dataset.rfind("/polyvertex_", 0) == 0) {  // connectivity sidecar: 0..n-1
      ++connectivity_items;
      std::vector<std::int64_t> index(n);
      H5Dread(d, H5T_NATIVE_INT64, H5S_ALL, H5S_ALL, H5P_DEFAULT, index.data());
      for (hsize_t k = 0; k < n; ++k) EXPECT_EQ(index[k], static_cast<std::int64_t>(k)) << dataset;
    }
    H5Tclose(ty), H5Sclose(sp), H5Dclose(d), H5Fclose(f);
  }
  // 6 grids x (connectivity + 3 geometry + at least id, r, material, flags, qw..qz).
  EXPECT_EQ(connectivity_items, 6u);
  EXPECT_GE(items, 6u * 13u);
  // Python's XML parser agrees, where available.
  if (std::system("/usr/bin/python3 -c 'import xml.etree.ElementTree' > /dev/null 2>&1") == 0) {
    const std::string cmd = "/usr/bin/python3 -c \"import xml.etree.ElementTree as E,sys; E.parse(sys.argv[1])\" '" + xdmf + "'";
    EXPECT_EQ(std::system(cmd.c_str()), 0);
  }
  EXPECT_THROW(WriteXdmf(dir / "missing.h5", dir / "x.xdmf"), FileError);
}

TEST(IoStoreH5py, PythonReadsTheStore) {
  if (std::system("/usr/bin/python3 -c 'import h5py' > /dev/null 2>&1") != 0) {
    // python3-h5py is in scripts/debian-packages.txt: in CI a missing h5py is a setup failure.
    if (std::getenv("CI") != nullptr) FAIL() << "/usr/bin/python3 cannot import h5py (CI is set)";
    GTEST_SKIP() << "/usr/bin/python3 cannot import h5py";
  }
  TempDir dir;
  const std::string store = MakeStore(dir);
  const Scan s1 = RandomScan(1, 9, 41);
  std::ostringstream py;
  py.precision(17);
  py << "import h5py, numpy as np, sys\n"
     << "f = h5py.File(sys.argv[1], 'r')\n"
     << "assert f.attrs['tomosinter_schema'] == 'tomosinter-experiment', f.attrs['tomosinter_schema']\n"
     << "assert int(f.attrs['schema_version']) == 1\n"
     << "assert f.attrs['title'] == 'xdmf test'\n"
     << "p = f['/scans/scan_0001/particles']\n"
     << "assert list(p.attrs['columns'])[:5] == ['id', 'x', 'y', 'z', 'r'], list(p.attrs['columns'])\n"
     << "assert p['x'].dtype == np.float64 and p['id'].dtype == np.int64 and p['flags'].dtype == np.uint32\n"
     << "assert p['x'].attrs['units'] == 'm'\n"
     << "assert p['x'].shape == (" << s1.particles.size() << ",)\n"
     << "assert p['x'][0] == " << s1.particles.position_m[0].x() << ", p['x'][0]\n"
     << "assert p['r'][-1] == " << s1.particles.radius_m.back() << "\n"
     << "assert p['id'][3] == " << s1.particles.id[3] << "\n"
     << "assert p['num_profiles'][2] == " << s1.particles.quality[2].num_profiles << "\n"
     << "c = f['/scans/scan_0001/contacts']\n"
     << "assert c['neck_radius'][0] == " << s1.contacts.neck_radius_m[0] << "\n"
     << "g = f['/scans/scan_0001']\n"
     << "assert g.attrs['time_s'] == " << s1.info.time_s << " and g.attrs['name'] == '" << s1.info.name << "'\n"
     << "assert list(g.attrs['shape_xyz']) == [" << s1.info.shape.nx << ", " << s1.info.shape.ny << ", " << s1.info.shape.nz << "]\n"
     << "assert np.isnan(g.attrs['coordination_interior'])\n"
     << "m = f['/scans/scan_0001/markers']\n"
     << "assert m['width'][1] == " << s1.markers.width_m[1] << "\n"
     << "t = f['/tracks']\n"
     << "assert t['particle_id'].shape == (2, 3) and t['particle_id'][1, 2] == -1 and t['particle_id'][1, 0] == 1007\n"
     << "assert np.isnan(t['rotation_deg'][1, 2]) and t['rotation_deg'][1, 1] == 3\n"
     << "fr = f['/simulations/run_a/frames/frame_0001']\n"
     << "assert fr.attrs['time_s'] == 10.0 and fr['particles/x'].shape == (6,)\n"
     << "cu = f['/simulations/run_a/curves/relative_density']\n"
     << "assert cu.attrs['unit'] == '1' and list(cu['sigma'][:]) == [0.01, 0.02]\n"
     << "assert f['/options/segment'].asstr()[()] == '[segment]\\nthreshold = 0.5\\n'\n"
     << "cal = f['/calibration/gb']\n"
     << "assert list(cal['parameter_names'].asstr()[:]) == ['delta_b_D_b0'] and cal['values'][0] == 9.5e-13\n"
     << "assert cal['covariance'].shape == (1, 1)\n"
     << "print('ok')\n";
  const std::string script = dir / "check.py";
  std::ofstream(script) << py.str();
  const std::string cmd = "/usr/bin/python3 '" + script + "' '" + store + "' > '" + (dir / "py.log") + "' 2>&1";
  const int rc = std::system(cmd.c_str());
  EXPECT_EQ(rc, 0) << ReadText(dir / "py.log");
}

TEST(IoDescribe, VolumeAndStore) {
  TempDir dir;
  VolumeF32 v(Shape3{5, 4, 3}, 0.0f, 2e-6);
  for (std::int64_t k = 0; k < v.size(); ++k) v.data()[k] = static_cast<float>(k);  // 0..59, mean 29.5
  v.data()[7] = std::nanf("");  // min/max/mean over the other 59
  WriteVolume(v, dir / "v.tif");
  const std::string text = DescribeFile(dir / "v.tif");
  EXPECT_NE(text.find("format: tiff, 1 file"), std::string::npos) << text;
  EXPECT_NE(text.find("shape: 5x4x3"), std::string::npos) << text;
  EXPECT_NE(text.find("float32"), std::string::npos) << text;
  EXPECT_NE(text.find("voxel size: 2e-06 m (from the file)"), std::string::npos) << text;
  const double mean = (59.0 * 60.0 / 2.0 - 7.0) / 59.0;
  std::ostringstream expect;
  expect.precision(6);
  expect << "min 0, max 59, mean " << mean;
  EXPECT_NE(text.find(expect.str()), std::string::npos) << text << "\nexpected " << expect.str();
  EXPECT_NE(text.find("NaN 1, Inf 0"), std::string::npos) << text;
  const std::string store = MakeStore(dir);
  const std::string st = DescribeFile(store);
  EXPECT_NE(st.find("schema tomosinter-experiment v1"), std::string::npos) << st;
  EXPECT_NE(st.find("scans: 3"), std::string::npos) << st;
  EXPECT_NE(st.find("particles 10, contacts 5, markers 4"), std::string::npos) << st;  // scan 2: 10 particles
  EXPECT_NE(st.find("truth scans: 1"), std::string::npos) << st;
  EXPECT_NE(st.find("tracks: 2 tracks x 3 scans"), std::string::npos) << st;
  EXPECT_NE(st.find("run_a: frames 2, curves relative_density"), std::string::npos) << st;
  EXPECT_NE(st.find("delta_b_D_b0 = 9.5e-13 +- 1e-13"), std::string::npos) << st;
  EXPECT_NE(st.find("stage options: segment"), std::string::npos) << st;
  EXPECT_THROW(DescribeFile(dir / "nothing.tif"), FileError);
}

}  // namespace
}  // namespace tomosinter
