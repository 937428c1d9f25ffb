// io/store.h: round trips of every core type, schema refusals, crash safety.
#include "io/store.h"

#include <hdf5.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <filesystem>

#include "io_test_util.h"
#include "store_factory.h"

namespace tomosinter {
namespace {

using testing::ExpectThrowWith;
using testing::RandomScan;
using testing::TempDir;

void ExpectSameParticles(const ParticleSet& a, const ParticleSet& b) {
  ASSERT_EQ(a.size(), b.size());
  EXPECT_EQ(a.id, b.id);
  EXPECT_EQ(a.radius_m, b.radius_m);  // float64 stored exactly
  EXPECT_EQ(a.material, b.material);
  EXPECT_EQ(a.flags, b.flags);
  for (std::int64_t k = 0; k < a.size(); ++k) {
    const auto i = static_cast<std::size_t>(k);
    EXPECT_EQ(a.position_m[i], b.position_m[i]);
    EXPECT_EQ(a.world_from_particle[i].coeffs(), b.world_from_particle[i].coeffs());
  }
  ASSERT_EQ(a.quality.size(), b.quality.size());
  for (std::size_t k = 0; k < a.quality.size(); ++k) {
    EXPECT_EQ(a.quality[k].fit_residual_m, b.quality[k].fit_residual_m);
    EXPECT_EQ(a.quality[k].centre_sigma_m, b.quality[k].centre_sigma_m);
    EXPECT_EQ(a.quality[k].radius_sigma_m, b.quality[k].radius_sigma_m);
    EXPECT_EQ(a.quality[k].num_profiles, b.quality[k].num_profiles);
  }
}

void ExpectSameScan(const Scan& a, const Scan& b) {
  EXPECT_EQ(a.info.name, b.info.name);
  EXPECT_EQ(a.info.time_s, b.info.time_s);
  EXPECT_EQ(a.info.temperature_K, b.info.temperature_K);
  EXPECT_EQ(a.info.voxel_size_m, b.info.voxel_size_m);
  EXPECT_EQ(a.info.shape, b.info.shape);
  EXPECT_EQ(a.info.origin_m, b.info.origin_m);
  EXPECT_EQ(a.info.source, b.info.source);
  ExpectSameParticles(a.particles, b.particles);
  EXPECT_EQ(a.contacts.i, b.contacts.i);
  EXPECT_EQ(a.contacts.j, b.contacts.j);
  EXPECT_EQ(a.contacts.overlap_m, b.contacts.overlap_m);
  EXPECT_EQ(a.contacts.neck_radius_m, b.contacts.neck_radius_m);
  EXPECT_EQ(a.contacts.flags, b.contacts.flags);
  ASSERT_EQ(a.contacts.evidence.size(), b.contacts.evidence.size());
  for (std::size_t k = 0; k < a.contacts.evidence.size(); ++k) {
    if (std::isnan(a.contacts.evidence[k])) EXPECT_TRUE(std::isnan(b.contacts.evidence[k])) << k;
    else EXPECT_EQ(a.contacts.evidence[k], b.contacts.evidence[k]) << k;
  }
  ASSERT_EQ(a.contacts.probability.size(), b.contacts.probability.size());
  for (std::size_t k = 0; k < a.contacts.probability.size(); ++k) {
    if (std::isnan(a.contacts.probability[k])) EXPECT_TRUE(std::isnan(b.contacts.probability[k])) << k;
    else EXPECT_EQ(a.contacts.probability[k], b.contacts.probability[k]) << k;
  }
  EXPECT_EQ(a.markers.particle, b.markers.particle);
  EXPECT_EQ(a.markers.direction_body, b.markers.direction_body);
  EXPECT_EQ(a.markers.width_m, b.markers.width_m);
  EXPECT_EQ(a.markers.depth_m, b.markers.depth_m);
  EXPECT_EQ(a.markers.shape, b.markers.shape);
  for (auto [x, y] : {std::pair{a.density_voxels, b.density_voxels}, std::pair{a.density_particles, b.density_particles},
                      std::pair{a.coordination_all, b.coordination_all},
                      std::pair{a.coordination_interior, b.coordination_interior},
                      std::pair{a.coordination_all_confirmed, b.coordination_all_confirmed},
                      std::pair{a.coordination_interior_confirmed, b.coordination_interior_confirmed}}) {
    if (std::isnan(x)) EXPECT_TRUE(std::isnan(y));
    else EXPECT_EQ(x, y);
  }
}

void ExpectSameCurve(const Curve& a, const Curve& b) {
  EXPECT_EQ(a.name, b.name);
  EXPECT_EQ(a.unit, b.unit);
  EXPECT_EQ(a.time_s, b.time_s);
  EXPECT_EQ(a.value, b.value);
  EXPECT_EQ(a.sigma, b.sigma);
}

TEST(IoStore, ScansRoundTripOverSeeds) {
  TempDir dir;
  const std::string path = dir / "e.h5";
  std::vector<Scan> scans;
  for (unsigned seed = 0; seed < 6; ++seed) scans.push_back(RandomScan(static_cast<int>(seed), 5 + 11 * static_cast<int>(seed), 100 + seed, seed % 2 == 0));
  scans.push_back(Scan{});  // empty scan: zero-length columns
  {
    ExperimentStore store = ExperimentStore::Create(path, {"sintering Cu", "", "", {{"beamline", "ID19"}, {"sample", "Cu-63um"}}});
    for (std::size_t k = 0; k < scans.size(); ++k) store.WriteScan(static_cast<std::int64_t>(k), scans[k]);
    store.Commit();
  }
  const ExperimentStore store = ExperimentStore::Open(path);
  ASSERT_EQ(store.NumScans(), static_cast<std::int64_t>(scans.size()));
  for (std::size_t k = 0; k < scans.size(); ++k) ExpectSameScan(scans[k], store.ReadScan(static_cast<std::int64_t>(k)));
  EXPECT_EQ(store.ReadScans().size(), scans.size());
  const ExperimentMetadata m = store.ReadMetadata();
  EXPECT_EQ(m.title, "sintering Cu");
  EXPECT_EQ(m.extra.at("beamline"), "ID19");
  EXPECT_EQ(m.extra.at("sample"), "Cu-63um");
  EXPECT_EQ(m.created.size(), 20u);  // 2026-01-01T00:00:00Z
  EXPECT_FALSE(m.tomosinter_version.empty());
}

TEST(IoStore, EverythingElseRoundTrips) {
  TempDir dir;
  const std::string path = dir / "e.h5";
  const Scan truth = RandomScan(0, 30, 7);
  Table motion{{"t", "rotation"}, {"s", "rad"}, {{0.0, 1.0, 2.0}, {0.0, 0.1, 0.25}}};
  Tracks tracks;
  tracks.num_scans = 3;
  tracks.track_id = {0, 1};
  tracks.particle_id = {10, 11, kInvalidParticleId, 20, 21, 22};
  tracks.rotation_deg = {0.0, 1.5, std::nan(""), 0.0, 2.0, 4.0};
  tracks.rolling_deg = {0.0, 0.5, std::nan(""), 0.0, 1.0, 3.0};
  tracks.extra["h_over_d"] = {0, 0.01, 0.02, 0, 0.03, 0.04};
  SimulationFrame f0{0.0, testing::RandomParticles(20, 3, false), {}};
  f0.contacts = testing::RandomContacts(f0.particles, 4);
  SimulationFrame f1{123.5, testing::RandomParticles(20, 5, false), {}};
  Curve dens{"relative_density", "1", {0, 60, 120}, {0.6, 0.62, 0.65}, {0.01, 0.01, 0.02}};
  Curve coord{"coordination", "1", {0, 60}, {5.0, 5.4}, {}};
  const HeatingSchedule heating = HeatingSchedule::RampAndDwell(300.0, 0.5, {1173.0, 1273.0}, {600.0, 1200.0});
  const std::vector<Material> materials = {MaterialPreset("copper"), MaterialPreset("ceramic-inclusion")};
  CalibrationResult cal;
  cal.parameter_names = {"delta_b_D_b0", "Q_b"};
  cal.values = {9.5e-13, 104e3};
  cal.covariance = {1e-27, 2e-12, 2e-12, 1e6};
  cal.curves = {dens, coord};
  cal.attributes = {{"termination", "converged"}, {"message", "ok"}};
  VolumeU16 volume = testing::RandomVolume<std::uint16_t>(Shape3{9, 8, 7}, 9, 1.6e-6);
  volume.set_origin_m(Vec3(1e-4, 0, 0));
  {
    ExperimentStore s = ExperimentStore::Create(path);
    s.WriteScan(0, RandomScan(0, 10, 1));
    s.WriteScanVolume(0, volume);
    s.WriteScan(1, RandomScan(1, 10, 2));  // volume by reference only (source does not exist)
    s.WriteTruthScan(0, truth);
    s.WriteTruthMotion("rigid", motion);
    s.WriteTracks(tracks);
    s.WriteSimulationFrame("run_a", 0, f0);
    s.WriteSimulationFrame("run_a", 1, f1);
    s.WriteSimulationCurve("run_a", dens);
    s.WriteSimulationOptions("run_a", "[dem]\ndt = 0.1\n");
    s.WriteCurve(dens);
    s.WriteCurve(coord);
    s.WriteHeatingSchedule(heating);
    s.WriteMaterials(materials);
    s.WriteCalibration("gb", cal);
    s.WriteStageOptions("segment", "[segment]\nthreshold = 0.5\n");
    s.WriteTable("/diagnostics/residuals", motion);
  }  // destructor commits
  const ExperimentStore s = ExperimentStore::Open(path);
  EXPECT_TRUE(s.HasScanVolume(0));
  EXPECT_FALSE(s.HasScanVolume(1));
  const auto v = std::get<VolumeU16>(s.ReadScanVolume(0));
  EXPECT_TRUE(testing::SameVoxels(volume, v));
  EXPECT_EQ(v.voxel_size_m(), 1.6e-6);
  EXPECT_EQ(v.origin_m(), volume.origin_m());
  EXPECT_THROW(s.ReadScanVolume(1), FileError);
  {
    // A volume without voxel size in a scan of unknown voxel size: the option, else an error.
    ExperimentStore w = ExperimentStore::Create(dir / "nosize.h5");
    w.WriteScan(0, Scan{});
    w.WriteScanVolume(0, VolumeU8(Shape3{2, 2, 2}, 1));
    w.Close();
    const ExperimentStore r = ExperimentStore::Open(dir / "nosize.h5");
    ExpectThrowWith<FileError>([&] { r.ReadScanVolume(0); }, {"nosize.h5", "no voxel size"});
    ReadOptions ro;
    ro.voxel_size_m = 5e-6;
    EXPECT_EQ(VoxelSizeOfAny(r.ReadScanVolume(0, ro)), 5e-6);
  }
  ASSERT_EQ(s.NumTruthScans(), 1);
  ExpectSameScan(truth, s.ReadTruthScan(0));
  EXPECT_EQ(s.TruthMotionNames(), std::vector<std::string>{"rigid"});
  const Table m = s.ReadTruthMotion("rigid");
  EXPECT_EQ(m.columns, motion.columns);
  EXPECT_EQ(m.units, motion.units);
  EXPECT_EQ(m.values, motion.values);
  ASSERT_TRUE(s.HasTracks());
  const Tracks t = s.ReadTracks();
  EXPECT_EQ(t.num_scans, 3);
  EXPECT_EQ(t.track_id, tracks.track_id);
  EXPECT_EQ(t.particle_id, tracks.particle_id);
  EXPECT_TRUE(std::isnan(t.rotation_deg[2]));
  EXPECT_EQ(t.rotation_deg[4], 2.0);
  EXPECT_EQ(t.rolling_deg[5], 3.0);
  EXPECT_EQ(t.extra.at("h_over_d"), tracks.extra.at("h_over_d"));
  EXPECT_EQ(s.SimulationNames(), std::vector<std::string>{"run_a"});
  ASSERT_EQ(s.NumSimulationFrames("run_a"), 2);
  const SimulationFrame g0 = s.ReadSimulationFrame("run_a", 0), g1 = s.ReadSimulationFrame("run_a", 1);
  EXPECT_EQ(g0.time_s, 0.0);
  EXPECT_EQ(g1.time_s, 123.5);
  ExpectSameParticles(f0.particles, g0.particles);
  ExpectSameParticles(f1.particles, g1.particles);
  EXPECT_EQ(g0.contacts.neck_radius_m, f0.contacts.neck_radius_m);
  EXPECT_TRUE(g1.contacts.empty());
  ExpectSameCurve(dens, s.ReadSimulationCurve("run_a", "relative_density"));
  EXPECT_EQ(s.ReadSimulationOptions("run_a"), "[dem]\ndt = 0.1\n");
  EXPECT_EQ(s.CurveNames(), (std::vector<std::string>{"coordination", "relative_density"}));
  ExpectSameCurve(coord, s.ReadCurve("coordination"));
  const auto h = s.ReadHeatingSchedule();
  ASSERT_TRUE(h.has_value());
  EXPECT_EQ(h->times_s(), heating.times_s());
  EXPECT_EQ(h->temperatures_K(), heating.temperatures_K());
  const auto mats = s.ReadMaterials();
  ASSERT_EQ(mats.size(), 2u);
  for (std::size_t k = 0; k < 2; ++k) {
    EXPECT_EQ(mats[k].name, materials[k].name);
    EXPECT_EQ(mats[k].delta_b_D_b0, materials[k].delta_b_D_b0);
    EXPECT_EQ(mats[k].Q_b, materials[k].Q_b);
    EXPECT_EQ(mats[k].youngs_modulus, materials[k].youngs_modulus);
    EXPECT_EQ(mats[k].dihedral_angle_deg, materials[k].dihedral_angle_deg);
    EXPECT_EQ(mats[k].sintering, materials[k].sintering);
    EXPECT_EQ(mats[k].DeltaB(1273.0), materials[k].DeltaB(1273.0));  // every field that DeltaB uses
  }
  const CalibrationResult c = s.ReadCalibration("gb");
  EXPECT_EQ(c.parameter_names, cal.parameter_names);
  EXPECT_EQ(c.values, cal.values);
  EXPECT_EQ(c.covariance, cal.covariance);
  EXPECT_EQ(c.attributes, cal.attributes);
  ASSERT_EQ(c.curves.size(), 2u);
  ExpectSameCurve(coord, c.curves[0]);  // sorted by name
  ExpectSameCurve(dens, c.curves[1]);
  EXPECT_EQ(s.StageNames(), std::vector<std::string>{"segment"});
  EXPECT_EQ(s.ReadStageOptions("segment"), "[segment]\nthreshold = 0.5\n");
  EXPECT_EQ(s.ReadStageOptions("track"), "");
  EXPECT_EQ(s.ReadTable("/diagnostics/residuals").values, motion.values);
}

TEST(IoStore, ExternalVolumes) {
  TempDir dir;
  const auto h5vol = testing::RandomVolume<float>(Shape3{5, 6, 7}, 31, 2e-6);
  const auto tifvol = testing::RandomVolume<std::uint8_t>(Shape3{4, 4, 3}, 32, 3e-6);
  WriteVolume(h5vol, dir / "recon.h5:/entry/data/vol");
  WriteVolume(tifvol, dir / "scan1.tif");
  {
    ExperimentStore s = ExperimentStore::Create(dir / "e.h5");
    s.WriteScan(0, RandomScan(0, 3, 1));
    s.WriteScan(1, RandomScan(1, 3, 2));
    s.LinkScanVolume(0, dir / "recon.h5:/entry/data/vol");
    s.LinkScanVolume(1, dir / "scan1.tif");
    EXPECT_THROW(s.LinkScanVolume(2, dir / "scan1.tif"), FileError);  // no scan_0002 yet
  }
  const ExperimentStore s = ExperimentStore::Open(dir / "e.h5");
  EXPECT_EQ(s.ReadScan(0).info.source, dir / "recon.h5:/entry/data/vol");
  EXPECT_TRUE(s.HasScanVolume(0));
  EXPECT_TRUE(s.HasScanVolume(1));
  const auto a = std::get<VolumeF32>(s.ReadScanVolume(0));  // through the external link
  EXPECT_TRUE(testing::SameVoxels(h5vol, a));
  EXPECT_EQ(a.voxel_size_m(), 2e-6);
  const auto b = std::get<VolumeU8>(s.ReadScanVolume(1));  // through the source path
  EXPECT_TRUE(testing::SameVoxels(tifvol, b));
  // The link is also visible to plain HDF5 readers as /scans/scan_0000/volume.
  EXPECT_TRUE(testing::SameVoxels(h5vol, std::get<VolumeF32>(ReadVolume(dir / "e.h5:/scans/scan_0000/volume"))));
  std::filesystem::remove(dir / "recon.h5");
  EXPECT_FALSE(s.HasScanVolume(0));
  ExpectThrowWith<FileError>([&] { s.ReadScanVolume(0); }, {"recon.h5"});
}

TEST(IoStore, RefusesForeignFiles) {
  TempDir dir;
  testing::WriteBytes(dir / "text.h5", "just text\n");
  ExpectThrowWith<FileError>([&] { ExperimentStore::Open(dir / "text.h5"); },
                             {dir / "text.h5", "not an HDF5 file", "tomosinter-experiment"});
  testing::WriteBytes(dir / "empty.h5", "");
  ExpectThrowWith<FileError>([&] { ExperimentStore::Open(dir / "empty.h5"); }, {dir / "empty.h5", "empty"});
  ExpectThrowWith<FileError>([&] { ExperimentStore::Open(dir / "missing.h5"); }, {dir / "missing.h5", "no such file"});
  // Plain HDF5 file (a volume), and files claiming other schemas / versions.
  WriteVolume(AnyVolume(VolumeU8(Shape3{2, 2, 2}, 0, 1e-6)), dir / "vol.h5");
  ExpectThrowWith<FileError>([&] { ExperimentStore::Open(dir / "vol.h5"); },
                             {dir / "vol.h5", "not a tomosinter experiment store", "schema_version = 1"});
  EXPECT_FALSE(ExperimentStore::IsStore(dir / "vol.h5"));
  auto forge = [&](const std::string& path, const char* schema, std::int64_t version) {
    { ExperimentStore::Create(path).Close(); }
    hid_t f = H5Fopen(path.c_str(), H5F_ACC_RDWR, H5P_DEFAULT);
    H5Adelete(f, "tomosinter_schema");
    H5Adelete(f, "schema_version");
    hid_t t = H5Tcopy(H5T_C_S1);
    H5Tset_size(t, std::strlen(schema));
    hid_t sp = H5Screate(H5S_SCALAR);
    hid_t a = H5Acreate2(f, "tomosinter_schema", t, sp, H5P_DEFAULT, H5P_DEFAULT);
    H5Awrite(a, t, schema);
    H5Aclose(a);
    a = H5Acreate2(f, "schema_version", H5T_STD_I64LE, sp, H5P_DEFAULT, H5P_DEFAULT);
    H5Awrite(a, H5T_NATIVE_INT64, &version);
    H5Aclose(a), H5Sclose(sp), H5Tclose(t), H5Fclose(f);
  };
  forge(dir / "v2.h5", "tomosinter-experiment", 2);
  ExpectThrowWith<FileError>([&] { ExperimentStore::Open(dir / "v2.h5"); },
                             {dir / "v2.h5", "found schema_version = 2", "reads schema_version = 1"});
  EXPECT_TRUE(ExperimentStore::IsStore(dir / "v2.h5"));
  forge(dir / "other.h5", "tomosinter-scene", 1);
  ExpectThrowWith<FileError>([&] { ExperimentStore::Open(dir / "other.h5"); },
                             {dir / "other.h5", "found tomosinter_schema = 'tomosinter-scene'", "tomosinter-experiment"});
}

TEST(IoStore, ReadOnlyRefusesWrites) {
  TempDir dir;
  ExperimentStore::Create(dir / "e.h5").Close();
  ExperimentStore s = ExperimentStore::Open(dir / "e.h5");
  ExpectThrowWith<FileError>([&] { s.WriteCurve(Curve{"c", "1", {0}, {1}, {}}); }, {dir / "e.h5", "read-only"});
  ExpectThrowWith<OptionError>([&] { s.ReadScan(-1); }, {"store index"});
}

TEST(IoStore, UncommittedChangesLeaveTheOldFile) {
  TempDir dir;
  const std::string path = dir / "e.h5";
  {
    ExperimentStore s = ExperimentStore::Create(path, {"version one", "", "", {}});
    s.WriteScan(0, RandomScan(0, 12, 1));
  }
  const auto before = std::filesystem::file_size(path);
  // A child writes a lot, then dies without committing (no destructors, no atexit).
  const pid_t child = fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    ExperimentStore s = ExperimentStore::Open(path, ExperimentStore::Mode::kWrite);
    s.WriteMetadata({"version two", "", "", {}});
    for (int k = 1; k < 5; ++k) s.WriteScan(k, RandomScan(k, 200, 10 + k));
    s.WriteScan(0, Scan{});
    _exit(0);
  }
  int status = 0;
  ASSERT_EQ(waitpid(child, &status, 0), child);
  ASSERT_TRUE(WIFEXITED(status));
  EXPECT_TRUE(std::filesystem::exists(path + ".tmp-" + std::to_string(child)));  // the abandoned copy
  EXPECT_EQ(std::filesystem::file_size(path), before);
  {
    const ExperimentStore s = ExperimentStore::Open(path);
    EXPECT_EQ(s.ReadMetadata().title, "version one");
    EXPECT_EQ(s.NumScans(), 1);
    ExpectSameScan(RandomScan(0, 12, 1), s.ReadScan(0));
  }
  // A child killed by SIGKILL while its store is open for writing.
  int pipefd[2];
  ASSERT_EQ(pipe(pipefd), 0);
  const pid_t victim = fork();
  ASSERT_GE(victim, 0);
  if (victim == 0) {
    ExperimentStore s = ExperimentStore::Open(path, ExperimentStore::Mode::kWrite);
    s.WriteMetadata({"version three", "", "", {}});
    const char ready = 'x';
    if (write(pipefd[1], &ready, 1) != 1) _exit(2);
    for (;;) pause();
  }
  char got = 0;
  ASSERT_EQ(read(pipefd[0], &got, 1), 1);
  kill(victim, SIGKILL);
  waitpid(victim, &status, 0);
  close(pipefd[0]);
  close(pipefd[1]);
  EXPECT_EQ(ExperimentStore::Open(path).ReadMetadata().title, "version one");
  // Commit publishes; Discard and an exception unwinding do not.
  {
    ExperimentStore s = ExperimentStore::Open(path, ExperimentStore::Mode::kWrite);
    s.WriteMetadata({"version four", "", "", {}});
    EXPECT_EQ(ExperimentStore::Open(path).ReadMetadata().title, "version one");  // not yet
    s.Commit();
    EXPECT_EQ(ExperimentStore::Open(path).ReadMetadata().title, "version four");
    s.WriteMetadata({"version five", "", "", {}});
    s.Discard();
  }
  EXPECT_EQ(ExperimentStore::Open(path).ReadMetadata().title, "version four");
  try {
    ExperimentStore s = ExperimentStore::Open(path, ExperimentStore::Mode::kWrite);
    s.WriteMetadata({"version six", "", "", {}});
    throw std::runtime_error("stage failed");
  } catch (const std::runtime_error&) {
  }
  EXPECT_EQ(ExperimentStore::Open(path).ReadMetadata().title, "version four");
  EXPECT_FALSE(std::filesystem::exists(path + ".tmp-" + std::to_string(getpid())));
}

}  // namespace
}  // namespace tomosinter
