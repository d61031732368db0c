// Resolution limit (limits.h): the fine-quad estimate, the InvalidInput it gives for an absurd unit, and the same
// error through runPipeline and the command-line tool (exit 2) instead of an out-of-memory kill.
#include "test_meshes.h"

#include "tmesh/limits.h"
#include "tmesh/pipeline.h"

#include <gtest/gtest.h>

#include <sys/wait.h>
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <limits>
#include <sstream>

using namespace tmesh;
using tmesh::testing::expectInvalid;
namespace fs = std::filesystem;

namespace {

Mesh cube(int n = 6, double scale = 1.0) {
  auto [V, F] = tmesh::testing::cubeMesh(n);
  return buildMesh(V * scale, F);
}

ParametrizationOptions withUnit(double unit) {
  ParametrizationOptions o;
  o.unitInEdgeLengths = unit;
  return o;
}

std::string messageOf(const std::function<void()>& fn) {
  try {
    fn();
  } catch (const InvalidInput& e) {
    return e.what();
  }
  return {};
}

} // namespace

TEST(ResolutionLimit, EstimateIsAreaTimesScaleSquared) {
  const Mesh m = cube(6);
  const double h = 1.0 / m.stats.meanEdgeLength;
  EXPECT_NEAR(estimateFineQuads(m, withUnit(1.0)), m.stats.area * h * h, 1e-9 * m.stats.area * h * h);
  // Quads scale as 1 / unit^2.
  EXPECT_NEAR(estimateFineQuads(m, withUnit(0.5)) / estimateFineQuads(m, withUnit(1.0)), 4.0, 1e-12);
  EXPECT_NEAR(estimateFineQuads(m, withUnit(1e-4)) / estimateFineQuads(m, withUnit(1.0)), 1e8, 1e-4);
  // Independent of the mesh's scale (unit is in mean edge lengths).
  const double a = estimateFineQuads(m, {});
  const double b = estimateFineQuads(cube(6, 1e-7), {}), c = estimateFineQuads(cube(6, 1e25), {});
  EXPECT_NEAR(b / a, 1.0, 1e-9);
  EXPECT_NEAR(c / a, 1.0, 1e-9);
}

TEST(ResolutionLimit, DefaultResolutionOfTheSharedMeshesPasses) {
  // Well inside the limit at the default unit and at unit 0.1 (100 x more quads).
  for (int n : {2, 8, 24}) {
    const Mesh m = cube(n);
    EXPECT_NO_THROW(checkResolution(m, {}));
    EXPECT_NO_THROW(checkResolution(m, withUnit(0.1)));
  }
  if (!tmesh::testing::sharedMeshesAvailable()) GTEST_SKIP() << "shared meshes not found";
  for (const auto& name : tmesh::testing::sharedMeshNames()) {
    const Mesh m = tmesh::testing::loadShared(name);
    EXPECT_LT(estimateFineQuads(m, {}), 0.6 * m.numFaces()) << name; // about 0.43 per triangle
    EXPECT_NO_THROW(checkResolution(m, withUnit(0.1))) << name;
  }
}

TEST(ResolutionLimit, EstimateMatchesTheExtractedQuadMesh) {
  // The estimate is the parametric area; the extracted count differs by the distortion of the map.
  auto [V, F] = tmesh::testing::torusMesh(48, 16);
  PipelineOptions options;
  options.until = Stage::Param;
  const LayoutResult r = runPipeline(V, F, options);
  ASSERT_TRUE(r.quads.has_value());
  const double estimate = estimateFineQuads(r.mesh, options.param);
  const double actual = r.stats["fine_quads"].get<double>();
  EXPECT_GT(actual, 0.5 * estimate) << "estimate " << estimate;
  EXPECT_LT(actual, 2.0 * estimate) << "estimate " << estimate;
}

TEST(ResolutionLimit, AbsurdUnitIsAClearInputError) {
  const Mesh m = cube(6);
  const std::string msg = messageOf([&] { checkResolution(m, withUnit(1e-4)); });
  ASSERT_FALSE(msg.empty()) << "unit 1e-4 was accepted";
  // Names the problem, the estimate, the limit, the memory and the way out.
  for (const char* needle : {"resolution is too fine", "unit of 0.0001", "fine quads", "limit 5e+06", "GB of memory",
                             "use a unit of at least", "--unit"})
    EXPECT_NE(msg.find(needle), std::string::npos) << "'" << needle << "' not in: " << msg;
  std::ostringstream estimate;
  estimate << std::setprecision(3) << estimateFineQuads(m, withUnit(1e-4));
  EXPECT_NE(msg.find("about " + estimate.str() + " fine quads"), std::string::npos) << msg;
}

TEST(ResolutionLimit, SuggestedUnitPassesAndASmallerOneFails) {
  const Mesh m = cube(6);
  const double limit = 1000;
  const std::string msg = messageOf([&] { checkResolution(m, withUnit(0.01), limit); });
  const auto at = msg.find("at least ");
  ASSERT_NE(at, std::string::npos) << msg;
  const double suggested = std::stod(msg.substr(at + 9));
  EXPECT_NO_THROW(checkResolution(m, withUnit(suggested), limit));
  EXPECT_LE(estimateFineQuads(m, withUnit(suggested)), limit);
  EXPECT_GT(estimateFineQuads(m, withUnit(suggested)), 0.99 * limit); // not needlessly coarse
  EXPECT_THROW(checkResolution(m, withUnit(0.98 * suggested), limit), InvalidInput);
  // The default limit is the one used without an argument.
  const double atDefault = std::sqrt(estimateFineQuads(m, {}) / kDefaultMaxFineQuads);
  EXPECT_NO_THROW(checkResolution(m, withUnit(atDefault * 1.01)));
  EXPECT_THROW(checkResolution(m, withUnit(atDefault * 0.99)), InvalidInput);
}

TEST(ResolutionLimit, OverflowingEstimateIsReportedNotInfinite) {
  const Mesh m = cube(2);
  EXPECT_TRUE(std::isinf(estimateFineQuads(m, withUnit(1e-200))));
  const std::string msg = messageOf([&] { checkResolution(m, withUnit(1e-200)); });
  EXPECT_NE(msg.find("more than 1e308 fine quads"), std::string::npos) << msg;
  EXPECT_EQ(msg.find("inf"), std::string::npos) << msg; // the suggested unit stays finite
  const double tiny = std::numeric_limits<double>::denorm_min();
  EXPECT_THROW(checkResolution(m, withUnit(tiny)), InvalidInput);
}

TEST(ResolutionLimit, InvalidUnitOrLimitIsAnInputError) {
  const Mesh m = cube(2);
  for (double unit : {0.0, -1.0, std::nan(""), std::numeric_limits<double>::infinity()})
    expectInvalid([&] { checkResolution(m, withUnit(unit)); }, "option unitInEdgeLengths must be > 0");
  for (double limit : {0.0, -5.0, std::nan("")})
    expectInvalid([&] { checkResolution(m, {}, limit); }, "fine quad limit must be a positive number");
  // A large unit (less than one quad) is not this check's business.
  EXPECT_NO_THROW(checkResolution(m, withUnit(1e6)));
}

namespace {

/// Runs the CLI with a memory cap, so that a missing check fails this test (std::bad_alloc: exit 1) instead of
/// having the machine's OOM killer end it. ulimit -v does not work with ASan's shadow memory: there the cap is
/// ASan's own hard_rss_limit_mb.
int runCliCapped(const std::string& args, std::string& err) {
  const fs::path dir = fs::temp_directory_path() / ("tmesh_limits_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const fs::path errFile = dir / "stderr.txt";
#if defined(__SANITIZE_ADDRESS__)
  const char* asan = std::getenv("ASAN_OPTIONS");
  const std::string cap = "ASAN_OPTIONS='" + std::string(asan ? asan : "") + ":hard_rss_limit_mb=3000' ";
#else
  const std::string cap = "ulimit -v 3000000; ";
#endif
  const std::string cmd =
      cap + "timeout 300 " + std::string(TMESH_CLI_PATH) + " " + args + " >/dev/null 2>" + errFile.string();
  const int status = std::system(cmd.c_str()); // /bin/sh -c
  std::ifstream e(errFile);
  err.assign(std::istreambuf_iterator<char>(e), {});
  std::error_code ec;
  fs::remove_all(dir, ec);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

} // namespace

TEST(ResolutionLimit, PipelineAndCliRejectAnAbsurdUnit) {
  // Needs the call `checkResolution(result.mesh, options.param)` in runPipeline (pipeline.cpp), before the field
  // stage whenever the parametrization stage will run.
  const auto arrays = tmesh::testing::cubeMesh(4); // not a structured binding: the lambda below captures V, F
  const RowMatrixXd& V = arrays.first;
  const RowMatrixXi& F = arrays.second;
  const Mesh m = buildMesh(V, F);
  const double unit = std::sqrt(estimateFineQuads(m, {}) / kDefaultMaxFineQuads) / 3; // 9 x the limit
  const fs::path obj = fs::temp_directory_path() / ("tmesh_limits_cube_" + std::to_string(::getpid()) + ".obj");
  {
    std::ofstream out(obj);
    out << std::setprecision(17);
    for (int i = 0; i < V.rows(); ++i)
      out << "v " << V(i, 0) << " " << V(i, 1) << " " << V(i, 2) << "\n";
    for (int f = 0; f < F.rows(); ++f)
      out << "f " << F(f, 0) + 1 << " " << F(f, 1) + 1 << " " << F(f, 2) + 1 << "\n";
  }
  const fs::path outDir = obj.string() + ".out";
  std::ostringstream args;
  args << std::setprecision(17) << "layout " << obj.string() << " --out " << outDir.string() << " --unit " << unit;
  std::string err;
  const int code = runCliCapped(args.str(), err);
  std::error_code ec;
  fs::remove(obj, ec);
  fs::remove_all(outDir, ec);
  EXPECT_EQ(code, 2) << "stderr: " << err
                     << "\n(exit 1 with bad_alloc: runPipeline does not call checkResolution before the param stage)";
  EXPECT_NE(err.find("resolution is too fine"), std::string::npos) << err;

  // Library callers get the same InvalidInput; until field is not affected.
  PipelineOptions options;
  options.param.unitInEdgeLengths = unit;
  options.until = Stage::Field;
  EXPECT_NO_THROW(runPipeline(V, F, options));
  if (code == 2) { // only when the check is in place: otherwise this would allocate without bound
    options.until = Stage::Param;
    expectInvalid([&] { runPipeline(V, F, options); }, "resolution is too fine");
  }
}
