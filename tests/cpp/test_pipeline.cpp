// The pipeline entry point and the command-line tool: statistics keys, stage selection, exit codes, files.
#include "test_meshes.h"

#include "tmesh/pipeline.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <set>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sys/wait.h>

using namespace tmesh;
namespace fs = std::filesystem;

namespace {

int runCli(const std::string& args, std::string* stderrText = nullptr) {
  fs::path err = fs::temp_directory_path() / ("tmesh_cli_err_" + std::to_string(::getpid()));
  std::string cmd = std::string(TMESH_CLI_PATH) + " " + args + " >/dev/null 2>" + err.string();
  int status = std::system(cmd.c_str());
  if (stderrText) {
    std::ifstream in(err);
    stderrText->assign(std::istreambuf_iterator<char>(in), {});
  }
  fs::remove(err);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

fs::path writeObj(const std::string& name, const std::string& text) {
  fs::path p = fs::temp_directory_path() / name;
  std::ofstream(p) << text;
  return p;
}

} // namespace

TEST(Pipeline, InfoStageReportsIndependentlyComputedCounts) {
  const auto mesh_VF = tmesh::testing::torusMesh(24, 16);
  const RowMatrixXd& V = mesh_VF.first;
  const RowMatrixXi& F = mesh_VF.second;
  PipelineOptions options;
  options.until = Stage::Info;
  LayoutResult r = runPipeline(V, F, options);
  ASSERT_EQ(r.stagesRun.size(), 1u);
  EXPECT_EQ(r.stats["vertices"], 24 * 16);
  EXPECT_EQ(r.stats["triangles"], 2 * 24 * 16);
  EXPECT_EQ(r.stats["edges"], 3 * 24 * 16);
  EXPECT_EQ(r.stats["euler_characteristic"], 0);
  EXPECT_EQ(r.stats["genus"], 1);
  EXPECT_FALSE(r.stats.contains("singularities")) << "keys appear only for stages that ran";
  EXPECT_TRUE(r.stats["seconds"].contains("info"));
  EXPECT_TRUE(r.stats["seconds"].contains("total"));
}

TEST(Pipeline, FieldStageAddsItsKeys) {
  const auto mesh_VF = tmesh::testing::cubeMesh(6);
  const RowMatrixXd& V = mesh_VF.first;
  const RowMatrixXi& F = mesh_VF.second;
  LayoutResult r = runPipeline(V, F);
  EXPECT_TRUE(r.stats.contains("feature_edges"));
  EXPECT_TRUE(r.stats.contains("singularities"));
  EXPECT_DOUBLE_EQ(r.stats["index_sum"].get<double>(), 2.0);
  auto j = layoutJson(r);
  EXPECT_EQ(j["singularities"].size(), r.stats["singularities"].get<size_t>());
}

TEST(Pipeline, UnknownOrUnimplementedStagesAreInputErrors) {
  tmesh::testing::expectInvalid([] { parseStage("quads"); }, "unknown stage 'quads'");
  if (lastImplementedStage() < Stage::Fit) {
    const auto mesh_VF = tmesh::testing::cubeMesh(2);
  const RowMatrixXd& V = mesh_VF.first;
  const RowMatrixXi& F = mesh_VF.second;
    PipelineOptions options;
    options.until = Stage::Fit;
    tmesh::testing::expectInvalid([&] { runPipeline(V, F, options); }, "not implemented");
  }
}

TEST(Pipeline, CancelThrowsCancelled) {
  const auto mesh_VF = tmesh::testing::cubeMesh(4);
  const RowMatrixXd& V = mesh_VF.first;
  const RowMatrixXi& F = mesh_VF.second;
  int calls = 0;
  ProgressCallback cancelAtSecondCall = [&](std::string_view, double) { return ++calls < 2; };
  EXPECT_THROW(runPipeline(V, F, {}, RowMatrixXi(0, 2), cancelAtSecondCall), Cancelled);
}

TEST(Pipeline, OptimizeAndFitCanBeCancelled) {
  const auto mesh_VF = tmesh::testing::cubeMesh(6);
  for (const char* stage : {"optimize", "fit"}) {
    bool seen = false;
    ProgressCallback cancelIn = [&](std::string_view s, double) {
      if (s == stage) seen = true;
      return s != stage;
    };
    EXPECT_THROW(runPipeline(mesh_VF.first, mesh_VF.second, {}, RowMatrixXi(0, 2), cancelIn), Cancelled) << stage;
    EXPECT_TRUE(seen) << stage << " reports progress";
  }
}

TEST(Pipeline, RerunFromALaterStageMatchesAFullRun) {
  const auto mesh_VF = tmesh::testing::cubeMesh(8);
  const LayoutResult first = runPipeline(mesh_VF.first, mesh_VF.second);
  PipelineOptions other;
  other.optimize.maxAspect = 1.5;
  other.fit.controlLevel = 0;
  const LayoutResult full = runPipeline(mesh_VF.first, mesh_VF.second, other);
  for (Stage from : {Stage::TMesh, Stage::Optimize}) {
    const LayoutResult again = rerunPipeline(first, other, from);
    EXPECT_EQ(again.stats["rerun_from"], stageName(from));
    for (const char* key : {"initial_patches", "patches", "t_joints", "fit_l2", "fit_control_points", "fine_quads"})
      EXPECT_EQ(again.stats[key], full.stats[key]) << key << " from " << stageName(from);
    ASSERT_TRUE(again.tmesh && full.tmesh);
    for (size_t q = 0; q < again.tmesh->quadPatch.size(); ++q)
      ASSERT_EQ(again.tmesh->quadPatch[q].patch, full.tmesh->quadPatch[q].patch);
    // The parametrization was not run again: its time is the first run's.
    EXPECT_EQ(again.stats["seconds"]["param"], first.stats["seconds"]["param"]);
    EXPECT_EQ(again.stagesRun, full.stagesRun);
  }
  // From the fit: the first run's T-mesh (aspect 4) with the other fit options.
  const LayoutResult fitAgain = rerunPipeline(first, other, Stage::Fit);
  EXPECT_EQ(fitAgain.stats["patches"], first.stats["patches"]);
  EXPECT_NE(fitAgain.stats["fit_control_points"], first.stats["fit_control_points"]); // level 0 instead of 1
  // A rerun of a rerun: the early stages' warnings (here the repair of an unreferenced vertex) stay, once.
  RowMatrixXd Vextra(mesh_VF.first.rows() + 1, 3);
  Vextra << mesh_VF.first, Eigen::RowVector3d(5, 5, 5);
  const LayoutResult repaired = runPipeline(Vextra, mesh_VF.second);
  ASSERT_FALSE(repaired.warnings.empty());
  const LayoutResult twice = rerunPipeline(rerunPipeline(repaired, other, Stage::Fit), other, Stage::Optimize);
  EXPECT_EQ(twice.warnings, runPipeline(Vextra, mesh_VF.second, other).warnings);
  EXPECT_EQ(twice.stats["patches"], full.stats["patches"]);
  // Bad requests.
  tmesh::testing::expectInvalid([&] { rerunPipeline(first, other, Stage::Param); }, "a rerun starts at");
  PipelineOptions fieldOnly;
  fieldOnly.until = Stage::Field;
  const LayoutResult early = runPipeline(mesh_VF.first, mesh_VF.second, fieldOnly);
  tmesh::testing::expectInvalid([&] { rerunPipeline(early, other, Stage::Optimize); }, "no fine quad mesh");
  PipelineOptions tooEarly;
  tooEarly.until = Stage::TMesh;
  tmesh::testing::expectInvalid([&] { rerunPipeline(first, tooEarly, Stage::Fit); }, "needs until");
}

TEST(Pipeline, TargetPatchesIsSharedByLooseParts) {
  // Two cubes, one with 4 times the other's area: one target for the object, the parts' counts add up to about
  // it, the bigger part holding most; a rerun from the optimization with the target gives the full run's layout.
  const auto a = tmesh::testing::cubeMesh(8);
  RowMatrixXd V(2 * a.first.rows(), 3);
  RowMatrixXi F(2 * a.second.rows(), 3);
  V << a.first, (2.0 * a.first).rowwise() + Eigen::RowVector3d(5, 0, 0);
  F << a.second, a.second.array() + int(a.first.rows());
  PipelineOptions o;
  o.until = Stage::Optimize;
  o.optimize.targetPatches = 60;
  const LayoutResult r = runPipeline(V, F, o);
  ASSERT_EQ(r.parts.size(), 2u);
  const int total = r.stats["patches"].get<int>();
  EXPECT_LE(total, 60);
  EXPECT_GE(total, 0.8 * 60);
  const int small = r.parts[0].result->stats["patches"].get<int>(), big = r.parts[1].result->stats["patches"].get<int>();
  EXPECT_GT(big, 2 * small) << small << " / " << big;
  for (const auto& part : r.parts) EXPECT_GT(part.result->stats["optimization"]["max_patch_area"].get<double>(), 0);
  PipelineOptions none = o;
  none.optimize.targetPatches = 0;
  const LayoutResult plain = runPipeline(V, F, none);
  const LayoutResult again = rerunPipeline(plain, o, Stage::Optimize);
  EXPECT_EQ(again.stats["patches"], r.stats["patches"]);
}

TEST(Pipeline, UserFeatureEdgesMustBeMeshEdges) {
  const auto mesh_VF = tmesh::testing::cubeMesh(2);
  const RowMatrixXd& V = mesh_VF.first;
  const RowMatrixXi& F = mesh_VF.second;
  RowMatrixXi E(1, 2);
  E << 0, int(V.rows()) + 5;
  tmesh::testing::expectInvalid([&] { runPipeline(V, F, {}, E); }, "out of range");
}

TEST(Cli, ExitCodesDistinguishBadInputFromSuccess) {
  fs::path good = writeObj("tmesh_cli_good.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n");
  fs::path quad = writeObj("tmesh_cli_quad.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n");
  fs::path nonManifold = writeObj("tmesh_cli_nm.obj",
                                  "v 0 0 0\nv 1 0 0\nv .5 1 0\nv .5 -1 0\nv .5 0 1\nf 1 2 3\nf 2 1 4\nf 1 2 5\n");
  std::string err;
  EXPECT_EQ(runCli("info " + good.string()), 0);
  EXPECT_EQ(runCli("info " + good.string() + " --json"), 0);
  EXPECT_EQ(runCli("info " + quad.string(), &err), 2);
  EXPECT_NE(err.find("face 0 has 4 corners"), std::string::npos) << err;
  EXPECT_EQ(runCli("info " + quad.string() + " --triangulate"), 0);
  EXPECT_EQ(runCli("info " + nonManifold.string()), 0) << "repaired: split into sheets";
  EXPECT_EQ(runCli("info " + nonManifold.string() + " --reject", &err), 2);
  EXPECT_NE(err.find("non-manifold edge"), std::string::npos) << err;
  EXPECT_EQ(runCli("info /nonexistent/file.obj", &err), 2);
  EXPECT_NE(err.find("no such file"), std::string::npos) << err;
  EXPECT_EQ(runCli("info"), 2) << "missing argument is a usage error";
  EXPECT_EQ(runCli("layout " + good.string() + " --out /tmp/x --until nonsense", &err), 2);
  EXPECT_NE(err.find("unknown stage"), std::string::npos) << err;
}

TEST(Cli, LayoutWritesJsonWithStats) {
  const auto mesh_VF = tmesh::testing::cubeMesh(4);
  const RowMatrixXd& V = mesh_VF.first;
  const RowMatrixXi& F = mesh_VF.second;
  std::ostringstream obj;
  for (int i = 0; i < V.rows(); ++i) obj << "v " << V(i, 0) << " " << V(i, 1) << " " << V(i, 2) << "\n";
  for (int f = 0; f < F.rows(); ++f) obj << "f " << F(f, 0) + 1 << " " << F(f, 1) + 1 << " " << F(f, 2) + 1 << "\n";
  fs::path in = writeObj("tmesh_cli_cube.obj", obj.str());
  fs::path out = fs::temp_directory_path() / "tmesh_cli_out";
  fs::remove_all(out);
  ASSERT_EQ(runCli("layout " + in.string() + " --out " + out.string() + " --until field -q"), 0);
  std::ifstream jf(out / "layout.json");
  ASSERT_TRUE(jf.good());
  auto j = nlohmann::json::parse(jf);
  EXPECT_EQ(j["stats"]["vertices"], V.rows());
  EXPECT_EQ(j["stats"]["euler_characteristic"], 2);
  EXPECT_EQ(j["stats"]["singularities"], 8);
  EXPECT_TRUE(j["stats"]["seconds"].contains("field"));

  // The whole pipeline: optimized T-mesh and fitted surface, with their files.
  fs::remove_all(out);
  ASSERT_EQ(runCli("layout " + in.string() + " --out " + out.string() + " --max-aspect 3 -q"), 0);
  std::ifstream jf2(out / "layout.json");
  auto j2 = nlohmann::json::parse(jf2);
  EXPECT_EQ(j2["stages"].back(), "fit");
  for (const char* key : {"initial_patches", "initial_t_joints", "patches", "optimization", "fit_l2", "fit_linf"})
    EXPECT_TRUE(j2["stats"].contains(key)) << key;
  EXPECT_LE(j2["stats"]["patches"].get<int>(), j2["stats"]["initial_patches"].get<int>());
  for (const auto& p : j2["patches"]) EXPECT_LE(p["aspect"].get<double>(), 3.0 * 1.05);
  EXPECT_GE(j2["fit"]["control_points"].size(), j2["stats"]["tmesh_vertices"].get<size_t>());
  ASSERT_EQ(j2["fit"]["face_patch"].size(), j2["fit"]["faces"].size());
  std::set<int> fitPatches;
  for (const auto& p : j2["fit"]["face_patch"]) fitPatches.insert(p.get<int>());
  EXPECT_EQ(fitPatches.size(), j2["stats"]["patches"].get<size_t>()); // every patch has control polygons
  for (const char* file : {"patches.obj", "tmesh.obj", "fit_control.obj", "fit.obj"})
    EXPECT_TRUE(fs::exists(out / file)) << file;
  // The alignment is a stage of its own, on by default; --no-align skips it, a bad --align-aspect is bad input.
  EXPECT_NE(std::find(j2["stages"].begin(), j2["stages"].end(), "align"), j2["stages"].end());
  EXPECT_TRUE(j2["stats"].contains("align_pairs"));
  fs::remove_all(out);
  ASSERT_EQ(runCli("layout " + in.string() + " --out " + out.string() + " --until align --no-align -q"), 0);
  auto j3 = nlohmann::json::parse(std::ifstream(out / "layout.json"));
  EXPECT_EQ(j3["stages"], nlohmann::json({"info", "field", "param"}));
  EXPECT_FALSE(j3["stats"].contains("align_pairs"));
  std::string err;
  EXPECT_EQ(runCli("layout " + in.string() + " --out " + out.string() + " --align-aspect 0.5", &err), 2);
  EXPECT_NE(err.find("--align-aspect: must be >= 1, got 0.5"), std::string::npos) << err; // checked when parsed
}

// A re-indexed mesh (MeshOptions::reorderMinTriangles) reports in the caller's order: param.obj lists the input's
// vertices and triangles as given, with each corner's (u, v), and layout.json's triangles are the input's.
TEST(Pipeline, ReindexedMeshReportsInTheCallersOrder) {
  const auto cube = tmesh::testing::cubeMesh(4);
  const auto sub = tmesh::testing::subdivideMidpoint(cube.first, cube.second, 1);
  const RowMatrixXd& V = sub.first;
  const RowMatrixXi& F = sub.second;
  PipelineOptions o;
  o.until = Stage::TMesh;
  o.mesh.reorderMinTriangles = 0;
  o.mesh.minTriangles = 0; // 768 triangles: not refined, the re-indexing is what is tested
  const LayoutResult r = runPipeline(V, F, o);
  ASSERT_TRUE(r.param && r.trianglePatches);
  int moved = 0;
  for (int f = 0; f < r.mesh.numFaces(); ++f) moved += r.mesh.faceOrigin[f] != f;
  EXPECT_GT(moved, 0);
  EXPECT_EQ(r.param->flippedTriangles, 0);
  const fs::path dir = fs::temp_directory_path() / "tmesh_reindexed_out";
  fs::remove_all(dir);
  writeLayoutFiles(r, dir.string());
  std::ifstream in(dir / "param.obj");
  std::vector<Eigen::RowVector3d> pos;
  std::vector<Eigen::RowVector2d> uv;
  std::vector<std::array<int, 6>> faces;
  for (std::string line; std::getline(in, line);) {
    std::istringstream ls(line);
    std::string tag;
    ls >> tag;
    if (tag == "v") {
      Eigen::RowVector3d p;
      ls >> p[0] >> p[1] >> p[2];
      pos.push_back(p);
    } else if (tag == "vt") {
      Eigen::RowVector2d t;
      ls >> t[0] >> t[1];
      uv.push_back(t);
    } else if (tag == "f") {
      std::array<int, 6> f{};
      char slash;
      for (int k = 0; k < 3; ++k) ls >> f[2 * k] >> slash >> f[2 * k + 1];
      faces.push_back(f);
    }
  }
  ASSERT_EQ(int(pos.size()), V.rows());
  ASSERT_EQ(int(faces.size()), F.rows());
  for (int v = 0; v < V.rows(); ++v) EXPECT_EQ(pos[v], V.row(v)) << v;
  std::vector<int> meshFace(F.rows(), -1);
  for (int f = 0; f < r.mesh.numFaces(); ++f) meshFace[r.mesh.faceOrigin[f]] = f;
  for (int t = 0; t < F.rows(); ++t) {
    // The corners in their cyclic order (the re-indexing starts each triangle at its lowest corner); each with the
    // (u, v) of that corner of the mesh triangle.
    int rot = -1;
    for (int r0 = 0; r0 < 3 && rot < 0; ++r0) {
      bool same = true;
      for (int k = 0; k < 3; ++k) same = same && faces[t][2 * ((k + r0) % 3)] - 1 == F(t, k);
      if (same) rot = r0;
    }
    ASSERT_GE(rot, 0) << t;
    for (int k = 0; k < 3; ++k) {
      const int c = (k + rot) % 3, v = faces[t][2 * c] - 1;
      int mk = 0;
      while (r.mesh.vertexOrigin[r.mesh.F(meshFace[t], mk)] != v) ++mk;
      const Eigen::RowVector2d expected = r.param->uv.row(3 * meshFace[t] + mk);
      EXPECT_EQ(uv[faces[t][2 * c + 1] - 1], expected) << t << " " << k;
    }
  }
  // Per input triangle: the patch of its mesh triangle.
  const auto j = layoutJson(r);
  ASSERT_EQ(int(j["triangles"].size()), F.rows());
  for (int t = 0; t < F.rows(); ++t) EXPECT_EQ(j["triangles"][t]["patch"], r.trianglePatches->patch[meshFace[t]]);
  fs::remove_all(dir);
}
