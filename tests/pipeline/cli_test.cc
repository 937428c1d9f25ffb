// End-to-end tests of the CLI through RunCli (the same function main() calls).
#include "pipeline/cli.h"

#include <unistd.h>

#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "core/error.h"
#include "io/store.h"
#include "pipeline/csv.h"
#include "pipeline/simulate_run.h"

namespace tomosinter::pipeline {
namespace {

namespace fs = std::filesystem;

int RunTomosinter(std::vector<std::string> args) {
  args.insert(args.begin(), "tomosinter");
  args.insert(args.begin() + 1, "--quiet");
  std::vector<char*> argv;
  for (auto& a : args) argv.push_back(a.data());
  return RunCli(static_cast<int>(argv.size()), argv.data());
}

class PipelineCli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("tomosinter_cli_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::create_directories(dir_);
    // Four copper spheres of 50 um (a tetrahedron with small overlaps).
    std::ofstream(P("p.csv")) << "id,x,y,z,r\n1,0,0,0,5e-5\n2,9.9e-5,0,0,5e-5\n"
                                 "3,4.95e-5,8.574e-5,0,5e-5\n4,4.95e-5,2.858e-5,8.083e-5,5e-5\n";
  }
  void TearDown() override { fs::remove_all(dir_); }
  std::string P(const std::string& name) const { return (dir_ / name).string(); }
  fs::path dir_;
};

TEST_F(PipelineCli, ExitCodes) {
  EXPECT_EQ(RunTomosinter({"--help"}), 0);
  EXPECT_EQ(RunTomosinter({"--version"}), 0);
  EXPECT_EQ(RunTomosinter({}), 2);
  EXPECT_EQ(RunTomosinter({"frobnicate"}), 2);
  EXPECT_EQ(RunTomosinter({"track"}), 3);
  EXPECT_EQ(RunTomosinter({"calibrate"}), 3);
  EXPECT_EQ(RunTomosinter({"info", P("missing.tif")}), 1);
  EXPECT_EQ(RunTomosinter({"--threads", "-1", "info", P("p.csv")}), 2);
}

TEST_F(PipelineCli, SimulateWritesContractCsv) {
  ASSERT_EQ(RunTomosinter({"simulate", "--particles", P("p.csv"), "--material", "copper", "--temperature",
                 "1273", "--until-time", "600", "--frames", "3", "--csv", P("sim"), "-o", P("e.h5")}),
            0);
  const CsvTable d = ReadCsv(P("sim/density.csv"));
  EXPECT_EQ(d.header, (std::vector<std::string>{"time", "value"}));
  EXPECT_EQ(d.rows.size(), 3u);
  const CsvTable p = ReadCsv(P("sim/particles.csv"));
  EXPECT_EQ(p.header, (std::vector<std::string>{"time", "id", "x", "y", "z", "r", "qw", "qx", "qy", "qz"}));
  EXPECT_EQ(p.rows.size(), 12u);  // 3 frames x 4 particles
  const CsvTable c = ReadCsv(P("sim/contacts.csv"));
  EXPECT_EQ(c.header, (std::vector<std::string>{"time", "i", "j", "overlap", "neck_radius"}));
  // Sintering brings the centres together: the overlap grows from frame 0 to the last.
  ASSERT_GE(c.rows.size(), 12u);  // 6 contacts in each frame
  EXPECT_GT(c.rows.back()[3], c.rows.front()[3]);
  const ExperimentStore store = ExperimentStore::Open(P("e.h5"));
  EXPECT_EQ(store.NumSimulationFrames("simulation"), 3);
  EXPECT_TRUE(fs::exists(P("e.xdmf")));
}

TEST_F(PipelineCli, SimulateRejectsNonsense) {
  EXPECT_EQ(RunTomosinter({"simulate", "--particles", P("p.csv"), "--material", "coper", "--temperature",
                 "1273", "--until-time", "1", "--csv", P("s")}),
            1);
  EXPECT_EQ(RunTomosinter({"simulate", "--particles", P("p.csv"), "--set", "gamma=1", "--temperature", "1273",
                 "--until-time", "1", "--csv", P("s")}),
            1);
  EXPECT_EQ(RunTomosinter({"simulate", "--particles", P("p.csv"), "--temperature", "1273", "--until-time", "1"}),
            1);  // nowhere to write
  EXPECT_FALSE(fs::exists(P("s")));
}

TEST_F(PipelineCli, SetRoutesMaterialAndSimulationKeys) {
  SimulateInputs in;
  in.particles_csv = P("p.csv");
  in.sets = {"delta_b_D_b0=2e-12", "eta=0.05", "num_frames=4"};
  in.temperature_K = 1300;
  in.until_time_s = 10;
  dem::Scene scene;
  dem::SimulationOptions opt;
  std::string toml;
  BuildSimulation(in, &scene, &opt, &toml);
  ASSERT_EQ(scene.materials.size(), 1u);
  EXPECT_DOUBLE_EQ(scene.materials[0].delta_b_D_b0, 2e-12);
  EXPECT_DOUBLE_EQ(scene.materials[0].eta, 0.05);
  EXPECT_EQ(opt.num_frames, 4);
  EXPECT_DOUBLE_EQ(opt.temperature_K, 1300);
  EXPECT_DOUBLE_EQ(opt.end_time_s, 10);
  EXPECT_NE(toml.find("delta_b_D_b0 = 2e-12"), std::string::npos) << toml;
}

TEST_F(PipelineCli, UntilDensityStopsTheRun) {
  SimulateInputs in;
  in.particles_csv = P("p.csv");
  in.temperature_K = 1273;
  in.until_time_s = 3600;
  in.frames = 3;
  const SimulateOutputs full = RunSimulation(in);
  ASSERT_GE(full.result.relative_density.size(), 2u);
  const double d0 = full.result.relative_density.value.front();
  const double d_end = full.result.relative_density.value.back();
  ASSERT_GT(d_end, d0);
  in.until_density = 0.5 * (d0 + d_end);
  const SimulateOutputs part = RunSimulation(in);
  EXPECT_EQ(part.result.summary.termination, dem::Termination::kDensity);
  EXPECT_LT(part.result.summary.final_time_s, 3600.0);
  EXPECT_GE(part.result.relative_density.value.back(), in.until_density);
  in.until_density = 1.5;
  EXPECT_THROW(RunSimulation(in), OptionError);
}

TEST_F(PipelineCli, SceneFileUnknownKeyIsAnError) {
  std::ofstream(P("s.toml")) << "[simulate]\nintegrator = \"implicit\"\nend_tme_s = 5\n";
  SimulateInputs in;
  in.scene_path = P("s.toml");
  in.particles_csv = P("p.csv");
  dem::Scene scene;
  dem::SimulationOptions opt;
  std::string toml;
  try {
    BuildSimulation(in, &scene, &opt, &toml);
    FAIL();
  } catch (const OptionError& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("end_tme_s"), std::string::npos) << m;
    EXPECT_NE(m.find("end_time_s"), std::string::npos) << m;
  }
}

}  // namespace
}  // namespace tomosinter::pipeline
