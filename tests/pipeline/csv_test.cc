#include "pipeline/csv.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "core/error.h"

namespace tomosinter::pipeline {
namespace {

namespace fs = std::filesystem;

class PipelineCsv : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("tomosinter_csv_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string Write(const std::string& name, const std::string& text) {
    const auto p = (dir_ / name).string();
    std::ofstream(p) << text;
    return p;
  }
  fs::path dir_;
};

TEST_F(PipelineCsv, MarkersTable) {
  MarkerSet m;
  m.Add(4, Vec3(0.0, 0.6, 0.8), 5e-6, 8e-6);
  m.Add(9, Vec3(1.0, 0.0, 0.0), 8e-6, 1.2e-5, MarkerShape::kCylinder);
  const CsvTable t = ReadCsv(Write("markers.csv", MarkersCsv(m)));
  ASSERT_EQ(t.header, (std::vector<std::string>{"particle", "dx", "dy", "dz", "width", "depth", "shape"}));
  ASSERT_EQ(t.rows.size(), 2u);
  EXPECT_DOUBLE_EQ(t.rows[0][0], 4.0);
  EXPECT_DOUBLE_EQ(t.rows[0][2], 0.6);
  EXPECT_DOUBLE_EQ(t.rows[0][5], 8e-6);
  EXPECT_DOUBLE_EQ(t.rows[1][6], 1.0);
  EXPECT_EQ(MarkersCsv(MarkerSet{}), "particle,dx,dy,dz,width,depth,shape\n");
}

TEST_F(PipelineCsv, ParticlesRoundTrip) {
  ParticleSet p;
  p.Add(3, Vec3(1e-4, 2e-4, 3e-4), 5e-5);
  p.Add(7, Vec3(-1e-4, 0, 1.5e-4), 4.5e-5);
  const auto path = (dir_ / "particles.csv").string();
  WriteFileAtomic(path, ParticlesCsv(p, 2e-6));
  const ParticleSet q = ReadParticlesCsv(path);
  ASSERT_EQ(q.size(), 2);
  EXPECT_EQ(q.id[1], 7);
  EXPECT_NEAR(q.position_m[0].y(), 2e-4, 1e-13);
  EXPECT_NEAR(q.radius_m[1], 4.5e-5, 1e-13);
  const CsvTable t = ReadCsv(path);
  EXPECT_TRUE(t.HasColumn("r_vox"));
  EXPECT_NEAR(t.rows[0][t.Column("r_vox")], 25.0, 1e-6);
}

// x_vox, y_vox, z_vox are indices of the scan's volume: (x - origin) / voxel size, where a slice viewer
// shows the sphere (a beamline volume's origin is rarely zero: the sample's is (-6, -6, 11.5) voxels).
TEST_F(PipelineCsv, VoxelColumnsAreIndicesOfTheVolume) {
  ParticleSet p;
  p.Add(1, Vec3(1e-4, 2e-4, 3e-4), 5e-5);
  const Vec3 origin(-1.2e-5, 4e-6, 2.3e-5);
  const auto path = (dir_ / "particles.csv").string();
  WriteFileAtomic(path, ParticlesCsv(p, 2e-6, origin));
  const CsvTable t = ReadCsv(path);
  EXPECT_NEAR(t.rows[0][t.Column("x_vox")], 56.0, 1e-9);
  EXPECT_NEAR(t.rows[0][t.Column("y_vox")], 98.0, 1e-9);
  EXPECT_NEAR(t.rows[0][t.Column("z_vox")], 138.5, 1e-9);
  EXPECT_NEAR(t.rows[0][t.Column("r_vox")], 25.0, 1e-9);
  EXPECT_NEAR(ReadParticlesCsv(path).position_m[0].x(), 1e-4, 1e-15);  // metres unchanged
}

TEST_F(PipelineCsv, BadFilesGiveOneLineErrors) {
  EXPECT_THROW(ReadCsv((dir_ / "missing.csv").string()), FileError);
  EXPECT_THROW(ReadCsv(Write("empty.csv", "")), FileError);
  EXPECT_THROW(ReadParticlesCsv(Write("nor.csv", "id,x,y,z\n1,0,0,0\n")), FileError);
  EXPECT_THROW(ReadParticlesCsv(Write("short.csv", "id,x,y,z,r\n1,0,0\n")), FileError);
  EXPECT_THROW(ReadParticlesCsv(Write("nan.csv", "id,x,y,z,r\n1,nan,0,0,1e-5\n")), FileError);
  EXPECT_THROW(ReadParticlesCsv(Write("neg.csv", "id,x,y,z,r\n1,0,0,0,-1e-5\n")), InputError);
  EXPECT_THROW(ReadParticlesCsv(Write("um.csv", "id,x,y,z,r\n1,0,0,0,50\n")), FileError);
  EXPECT_THROW(ReadParticlesCsv(Write("dup.csv", "id,x,y,z,r\n1,0,0,0,1e-5\n1,1,0,0,1e-5\n")),
               InputError);
  try {
    ReadCsv(Write("text.csv", "time,temperature\n0,abc\n"));
    FAIL();
  } catch (const FileError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("text.csv"), std::string::npos);
    EXPECT_NE(m.find("line 2"), std::string::npos);
    EXPECT_NE(m.find("temperature"), std::string::npos);
  }
}

TEST_F(PipelineCsv, ScheduleAndContacts) {
  const auto s = ReadScheduleCsv(Write("T.csv", "time,temperature\n0,300\n600,1300\n"));
  EXPECT_DOUBLE_EQ(s.TemperatureAt(300), 800);
  EXPECT_THROW(ReadScheduleCsv(Write("T2.csv", "time,temperature\n0,300\n0,1300\n")), FileError);
  const auto c = ReadContactsCsv(Write("c.csv", "i,j,overlap,neck_radius\n2,1,1e-7,3e-6\n"));
  ASSERT_EQ(c.size(), 1);
  EXPECT_EQ(c.i[0], 1);
  EXPECT_DOUBLE_EQ(c.neck_radius_m[0], 3e-6);
}

TEST_F(PipelineCsv, AtomicWriteKeepsOldFileOnFailure) {
  const auto path = (dir_ / "keep.csv").string();
  WriteFileAtomic(path, "old\n");
  // A target that is a directory cannot be replaced: the write fails and nothing else changes.
  const auto dir_target = (dir_ / "adir").string();
  fs::create_directories(dir_target + "/x");
  EXPECT_THROW(WriteFileAtomic(dir_target, "new\n"), FileError);
  std::ifstream in(path);
  std::string s;
  std::getline(in, s);
  EXPECT_EQ(s, "old");
  for (const auto& e : fs::directory_iterator(dir_))
    EXPECT_EQ(e.path().string().find(".tmp-"), std::string::npos) << e.path();
}

}  // namespace
}  // namespace tomosinter::pipeline
