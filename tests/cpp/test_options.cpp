// The range tables beside the options structs (options.h), the validate() that reads them, and the CLI built from
// them: every bound is accepted, the value just outside it is rejected with a message naming the option.

#include "tmesh/pipeline.h"

#include "test_meshes.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <sstream>
#include <string>
#include <sys/wait.h>
#include <unistd.h>

namespace {

using namespace tmesh;
namespace fs = std::filesystem;

constexpr double kInf = std::numeric_limits<double>::infinity();

/// validate() on `options` with `field` set to `value`: "" if accepted, else the InvalidInput message.
template <class Options>
std::string validateWith(const OptionField<Options>& field, double value) {
  Options o;
  if (field.real) o.*field.real = value;
  else o.*field.integer = int(value);
  try {
    validate(o);
  } catch (const InvalidInput& e) {
    return e.what();
  }
  return {};
}

/// Every row of a table: the default is valid, each closed end accepted and the value just beyond it (the next
/// double, or the next integer) rejected, each open end rejected and the value just inside accepted, 0 accepted
/// where it is special, NaN and infinity rejected; each rejection names the option.
template <class Options, std::size_t N>
void checkTable(const OptionField<Options> (&fields)[N]) {
  EXPECT_NO_THROW(validate(Options{}));
  for (const OptionField<Options>& f : fields) {
    SCOPED_TRACE(f.name);
    const OptionRange& r = f.range;
    EXPECT_TRUE(r.contains(f.defaultValue())) << "default " << f.defaultValue();
    auto outward = [&](double v, double dir) { return f.isInteger() ? v + dir : std::nextafter(v, dir * kInf); };
    auto accepted = [&](double v) { EXPECT_EQ(validateWith(f, v), "") << "rejected " << v; };
    auto rejected = [&](double v) {
      if (r.zero && v == 0) return; // 0 is valid there whatever the interval
      const std::string message = validateWith(f, v);
      EXPECT_NE(message.find(std::string("option ") + f.name + " must be " + r.describe()), std::string::npos)
          << "value " << v << ": '" << message << "'";
    };
    if (std::isfinite(r.min)) {
      if (r.minOpen) rejected(r.min), accepted(outward(r.min, 1));
      else accepted(r.min), rejected(outward(r.min, -1));
    }
    if (std::isfinite(r.max)) {
      if (r.maxOpen) rejected(r.max), accepted(outward(r.max, -1));
      else accepted(r.max), rejected(outward(r.max, 1));
    }
    if (r.zero) accepted(0);
    if (!f.isInteger()) {
      rejected(std::numeric_limits<double>::quiet_NaN());
      rejected(kInf);
      rejected(-kInf);
    }
  }
}

TEST(Options, MeshBoundsAcceptedJustOutsideRejected) { checkTable(kMeshOptionFields); }
TEST(Options, FeatureBoundsAcceptedJustOutsideRejected) { checkTable(kFeatureOptionFields); }
TEST(Options, CrossFieldBoundsAcceptedJustOutsideRejected) { checkTable(kCrossFieldOptionFields); }
TEST(Options, ParametrizationBoundsAcceptedJustOutsideRejected) { checkTable(kParametrizationOptionFields); }
TEST(Options, AlignmentBoundsAcceptedJustOutsideRejected) { checkTable(kAlignmentOptionFields); }
TEST(Options, TMeshBoundsAcceptedJustOutsideRejected) { checkTable(kTMeshOptionFields); }
TEST(Options, OptimizationBoundsAcceptedJustOutsideRejected) { checkTable(kOptimizationOptionFields); }
TEST(Options, FitBoundsAcceptedJustOutsideRejected) { checkTable(kFitOptionFields); }

TEST(Options, MessagesNameTheOptionAndTheValue) {
  OptimizationOptions o;
  o.maxAspect = 0.5;
  tmesh::testing::expectInvalid([&] { validate(o); },
                                "T-mesh optimization: option maxAspect must be 0 (off) or >= 1, got 0.5");
  o.maxAspect = std::nextafter(1.0, 0.0); // prints as itself, not as the bound
  tmesh::testing::expectInvalid([&] { validate(o); }, "got 0.9999999999999999");
  PipelineOptions p;
  p.mesh.minTriangles = 10000001;
  tmesh::testing::expectInvalid([&] { validate(p); },
                                "mesh: option minTriangles must be in [0, 10000000] (0: never), got 10000001");
  p = {};
  p.features.sharpAngleDegrees = 180;
  tmesh::testing::expectInvalid([&] { validate(p); },
                                "features: option sharpAngleDegrees must be in (0, 180), got 180");
  p = {};
  p.param.unitInEdgeLengths = 0;
  tmesh::testing::expectInvalid([&] { validate(p); }, "parametrization: option unitInEdgeLengths must be > 0, got 0");
  EXPECT_NO_THROW(validate(PipelineOptions{}));
}

TEST(Options, RangesInWords) {
  EXPECT_EQ(OptionRange::open(0, 180).describe(), "in (0, 180)");
  EXPECT_EQ(OptionRange::closedOpen(0, 1).withZero("off").describe(), "in [0, 1) (0: off)");
  EXPECT_EQ(OptionRange::atLeast(1).withZero("off").describe(), "0 (off) or >= 1");
  EXPECT_EQ(OptionRange::above(0).describe(), "> 0");
  EXPECT_EQ(OptionRange::any().describe(), "a finite number");
  EXPECT_FALSE(OptionRange::any().contains(kInf));
}

/// The front ends share the sharp angle: one default and one range for the mesh statistics and the features.
TEST(Options, SharpAngleIsOneSetting) {
  EXPECT_EQ(MeshOptions{}.sharpAngleDegrees, FeatureOptions{}.sharpAngleDegrees);
  const OptionRange& a = optionField(kMeshOptionFields, &MeshOptions::sharpAngleDegrees).range;
  const OptionRange& b = optionField(kFeatureOptionFields, &FeatureOptions::sharpAngleDegrees).range;
  EXPECT_EQ(a.describe(), b.describe());
}

/// The stages check their options with the same tables (a value validate() rejects fails the stage too).
TEST(Options, StagesUseTheTables) {
  const RowMatrixXd V = (RowMatrixXd(3, 3) << 0, 0, 0, 1, 0, 0, 0, 1, 0).finished();
  const RowMatrixXi F = (RowMatrixXi(1, 3) << 0, 1, 2).finished();
  MeshOptions m;
  m.sharpAngleDegrees = 0;
  tmesh::testing::expectInvalid([&] { buildMesh(V, F, m); }, "option sharpAngleDegrees must be in (0, 180)");
  PipelineOptions p;
  p.mesh.remeshEdgeLength = -1;
  tmesh::testing::expectInvalid([&] { runPipeline(V, F, p); }, "option remeshEdgeLength must be >= 0 (0: automatic)");
}

struct CliRun {
  int code = -1;
  std::string out, err;
};

CliRun runCli(const std::string& args) {
  const fs::path base = fs::temp_directory_path() / ("tmesh_options_cli_" + std::to_string(::getpid()));
  const std::string cmd = std::string(TMESH_CLI_PATH) + " " + args + " >" + base.string() + ".out 2>" +
                          base.string() + ".err";
  const int status = std::system(cmd.c_str());
  CliRun r;
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  for (auto [suffix, text] : {std::pair{".out", &r.out}, std::pair{".err", &r.err}}) {
    std::ifstream in(base.string() + suffix);
    text->assign(std::istreambuf_iterator<char>(in), {});
    fs::remove(base.string() + suffix);
  }
  return r;
}

/// The CLI's help states the ranges of the tables and the remesh thresholds of MeshOptions, and a value outside a
/// range is a usage error (exit code 2) naming the flag, before the mesh is read.
TEST(Options, CliHelpAndChecksComeFromTheTables) {
  const CliRun help = runCli("layout --help");
  EXPECT_EQ(help.code, 0);
  const std::string maxAspect =
      optionField(kOptimizationOptionFields, &OptimizationOptions::maxAspect).range.describe();
  EXPECT_NE(help.out.find("valid: " + maxAspect), std::string::npos) << help.out;
  std::ostringstream remesh;
  remesh << "more than " << 100 * MeshOptions::kSliverShare << "% of the triangles have an angle under "
         << MeshOptions::kSliverAngleDegrees << " degrees";
  EXPECT_NE(help.out.find(remesh.str()), std::string::npos) << help.out;
  const CliRun bad = runCli("layout missing.obj --out /nonexistent --max-aspect 0.5");
  EXPECT_EQ(bad.code, 2);
  EXPECT_NE(bad.err.find("--max-aspect"), std::string::npos) << bad.err;
  EXPECT_NE(bad.err.find("must be " + maxAspect + ", got 0.5"), std::string::npos) << bad.err;
  const CliRun level = runCli("info missing.obj --fit-level 2");
  EXPECT_EQ(level.code, 2);
  EXPECT_NE(level.err.find("--fit-level"), std::string::npos) << level.err;
}

} // namespace
