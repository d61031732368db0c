// Robustness: replay of the fuzzers' regression inputs, every class of bad input through the command-line tool
// (exit 2 naming the problem, or exit 0 with a correct result), scale invariance, and perturbed shared meshes through
// runPipeline(until field). docs/robustness.md lists the outcome of each input class.
#include "test_meshes.h"

#include "detail/param_stage.h"

#include "../../native/fuzz/fuzz_harness.h"
#include "tmesh/pipeline.h"

#include <gtest/gtest.h>

#include <OpenMesh/Core/System/omstream.hh>

#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <iomanip>
#include <iostream>
#include <random>
#include <sstream>

using namespace tmesh;
namespace fs = std::filesystem;
using tmesh::testing::MeshArrays;

namespace {

/// tests/fuzz_corpus, found next to this source file (no build-system support needed).
fs::path corpusRoot() { return fs::path(__FILE__).parent_path() / ".." / "fuzz_corpus"; }

/// A private scratch folder for this test process, removed at exit.
fs::path scratch() {
  struct Dir {
    fs::path path = fs::temp_directory_path() / ("tmesh_robust_" + std::to_string(::getpid()));
    Dir() { fs::create_directories(path); }
    ~Dir() {
      std::error_code ec;
      fs::remove_all(path, ec);
    }
  };
  static Dir dir;
  return dir.path;
}

struct CliRun {
  int code = -1;
  std::string out, err;
};

CliRun runCli(const std::string& args) {
  const fs::path out = scratch() / "stdout.txt", err = scratch() / "stderr.txt";
  const std::string cmd = std::string(TMESH_CLI_PATH) + " " + args + " >" + out.string() + " 2>" + err.string();
  const int status = std::system(cmd.c_str());
  CliRun r;
  r.code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::ifstream o(out), e(err);
  r.out.assign(std::istreambuf_iterator<char>(o), {});
  r.err.assign(std::istreambuf_iterator<char>(e), {});
  return r;
}

fs::path writeFile(const std::string& name, const std::string& bytes) {
  fs::path p = scratch() / name;
  std::ofstream(p, std::ios::binary) << bytes;
  return p;
}

std::string objText(const RowMatrixXd& V, const RowMatrixXi& F) {
  std::ostringstream os;
  os << std::setprecision(17);
  for (int i = 0; i < V.rows(); ++i) os << "v " << V(i, 0) << " " << V(i, 1) << " " << V(i, 2) << "\n";
  for (int f = 0; f < F.rows(); ++f) os << "f " << F(f, 0) + 1 << " " << F(f, 1) + 1 << " " << F(f, 2) + 1 << "\n";
  return os.str();
}

fs::path writeObj(const std::string& name, const MeshArrays& m) { return writeFile(name, objText(m.first, m.second)); }

/// Expects exit code 2 and a message on stderr containing `needle`.
void expectRejected(const std::string& args, const std::string& needle) {
  CliRun r = runCli("info " + args);
  EXPECT_EQ(r.code, 2) << args << "\nstderr: " << r.err;
  EXPECT_NE(r.err.find(needle), std::string::npos) << args << ": stderr '" << r.err << "' lacks '" << needle << "'";
}

/// `tmesh info FILE --json`: expects exit 0 and returns the statistics (and the warnings on stderr).
nlohmann::json infoJson(const fs::path& file, const std::string& extra = "", std::string* warnings = nullptr) {
  CliRun r = runCli("info " + file.string() + " --json " + extra);
  EXPECT_EQ(r.code, 0) << file << "\nstderr: " << r.err;
  if (warnings) *warnings = r.err;
  if (r.code != 0) return nlohmann::json::object();
  return nlohmann::json::parse(r.out);
}

/// `tmesh layout FILE --until field`: expects exit 0 and returns layout.json's "stats"; checks Poincare-Hopf.
nlohmann::json fieldStats(const fs::path& file, const std::string& extra = "") {
  const fs::path out = scratch() / (file.stem().string() + "_out");
  fs::remove_all(out);
  CliRun r = runCli("layout " + file.string() + " --out " + out.string() + " --until field -q " + extra);
  EXPECT_EQ(r.code, 0) << file << "\nstderr: " << r.err;
  std::ifstream in(out / "layout.json");
  if (r.code != 0 || !in) return nlohmann::json::object();
  nlohmann::json stats = nlohmann::json::parse(in)["stats"];
  EXPECT_DOUBLE_EQ(stats["index_sum"].get<double>(), stats["euler_characteristic"].get<double>())
      << file << ": index sum is not the Euler characteristic";
  return stats;
}

MeshArrays scaled(MeshArrays m, double s) {
  m.first *= s;
  return m;
}

/// n disjoint copies of a mesh, spaced along x.
MeshArrays copies(const MeshArrays& m, int n, double spacing) {
  RowMatrixXd V(m.first.rows() * n, 3);
  RowMatrixXi F(m.second.rows() * n, 3);
  for (int c = 0; c < n; ++c) {
    V.middleRows(c * m.first.rows(), m.first.rows()) = m.first;
    V.middleRows(c * m.first.rows(), m.first.rows()).col(0).array() += c * spacing;
    F.middleRows(c * m.second.rows(), m.second.rows()) = (m.second.array() + int(c * m.first.rows())).matrix();
  }
  return {V, F};
}

} // namespace

// ---------------------------------------------------------------------------------------------------------------
// Fuzzer regression inputs
// ---------------------------------------------------------------------------------------------------------------

TEST(RobustnessFuzzCorpus, EveryStoredInputIsAcceptedOrRejectedCleanly) {
  omerr().disable(); // OpenMesh's readers print every parse error
  struct Target {
    const char* name;
    bool (*run)(const uint8_t*, size_t);
  };
  const Target targets[] = {{"fuzz_readers", &tmesh::fuzz::runReaderInput},
                            {"fuzz_pipeline", &tmesh::fuzz::runPipelineInput}};
  int replayed = 0;
  for (const auto& t : targets) {
    const fs::path dir = corpusRoot() / t.name;
    ASSERT_TRUE(fs::is_directory(dir)) << "regression inputs not found at " << dir;
    std::vector<fs::path> files;
    for (const auto& e : fs::directory_iterator(dir))
      if (e.is_regular_file()) files.push_back(e.path());
    std::sort(files.begin(), files.end());
    int accepted = 0;
    for (const auto& p : files) {
      std::ifstream in(p, std::ios::binary);
      std::string bytes((std::istreambuf_iterator<char>(in)), {});
      try {
        accepted += t.run(reinterpret_cast<const uint8_t*>(bytes.data()), bytes.size());
      } catch (const std::exception& e) {
        ADD_FAILURE() << t.name << " on " << p.filename() << ": " << e.what();
      }
      ++replayed;
    }
    // the seeds are valid inputs: at least those must get through
    EXPECT_GT(accepted, 0) << t.name << ": no stored input was accepted (is the decoder broken?)";
  }
  EXPECT_GE(replayed, 10);
  omerr().enable();
}

// ---------------------------------------------------------------------------------------------------------------
// Bad input through the command-line tool
// ---------------------------------------------------------------------------------------------------------------

TEST(RobustnessCli, EmptyMeshes) {
  expectRejected(writeFile("empty.obj", "").string(), "contains no vertices");
  expectRejected(writeFile("comments.obj", "# nothing here\n\n").string(), "contains no vertices");
  expectRejected(writeFile("points.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\n").string(), "no triangles");
  expectRejected(writeFile("empty.off", "OFF\n0 0 0\n").string(), "no vertices");
  expectRejected(writeFile("empty.stl", "").string(), "cannot read");
}

TEST(RobustnessCli, OneTriangle) {
  fs::path p = writeFile("one.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
  auto s = infoJson(p);
  EXPECT_EQ(s["vertices"], 3);
  EXPECT_EQ(s["triangles"], 1);
  EXPECT_EQ(s["boundary_loops"], 1);
  EXPECT_EQ(s["euler_characteristic"], 1);
  EXPECT_EQ(s["genus"], 0);
  auto f = fieldStats(p);
  EXPECT_EQ(f["feature_edges"], 0) << "boundary edges are not listed as interior features";
}

TEST(RobustnessCli, ZeroAreaAndNeedleTriangles) {
  // A zero-area sliver (0, 4, 2) between two triangles of a square: repaired by a flip, or rejected with --reject.
  fs::path sliver = writeFile("sliver.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv .5 .5 0\n"
                                            "f 1 2 5\nf 2 3 5\nf 1 5 3\nf 1 3 4\n");
  std::string warnings;
  auto s = infoJson(sliver, "", &warnings);
  EXPECT_EQ(s["triangles"], 4);
  EXPECT_NE(warnings.find("zero-area"), std::string::npos) << warnings;
  expectRejected(sliver.string() + " --reject", "triangle 2 has zero area");
  fieldStats(sliver);
  // An isolated zero-area triangle cannot be flipped away: it carries no surface and is dropped; when nothing else is
  // left, the mesh is rejected, naming it.
  expectRejected(writeFile("collinear.obj", "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n").string(),
                 "triangle 0 has zero area; every triangle has zero area");
  std::string dropped;
  auto c = infoJson(writeFile("collinear_beside.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 5 0 0\nv 6 0 0\nv 7 0 0\n"
                                                      "f 1 2 3\nf 4 5 6\n"),
                    "", &dropped);
  EXPECT_EQ(c["triangles"], 1);
  EXPECT_NE(dropped.find("dropped the 1 that no edge flip could repair"), std::string::npos) << dropped;
  // A triangle with a repeated corner is dropped (or rejected).
  fs::path repeated = writeFile("repeated.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 1 2\n");
  EXPECT_EQ(infoJson(repeated)["triangles"], 1);
  expectRejected(repeated.string() + " --reject", "triangle 1 is degenerate");
  // Needle triangles (aspect ratio 1e7) are valid input: accepted, and the field obeys Poincare-Hopf.
  RowMatrixXd V(6, 3);
  V << 0, 0, 0, 1, 0, 0, 2, 0, 0, 0, 1e-7, 0, 1, 1e-7, 0, 2, 1e-7, 0;
  RowMatrixXi F(4, 3);
  F << 0, 1, 4, 0, 4, 3, 1, 2, 5, 1, 5, 4;
  fs::path needles = writeObj("needles.obj", {V, F});
  auto n = infoJson(needles);
  EXPECT_EQ(n["triangles"], 4);
  EXPECT_EQ(n["boundary_loops"], 1);
  fieldStats(needles);
}

TEST(RobustnessCli, DuplicateVerticesFacesAndUnreferencedVertices) {
  // Vertex 5 duplicates vertex 1; triangle 3 duplicates triangle 0 (rotated); vertex 6 is unreferenced.
  fs::path dup = writeFile("dups.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 1 0 0\nv 9 9 9\n"
                                       "f 1 2 3\nf 1 3 4\nf 5 3 1\nf 2 3 1\n");
  std::string warnings;
  auto s = infoJson(dup, "", &warnings);
  EXPECT_EQ(s["vertices"], 4);
  EXPECT_EQ(s["triangles"], 2) << "after merging vertex 5 into 1, triangles 2 and 3 duplicate triangle 0";
  EXPECT_EQ(s["boundary_loops"], 1);
  EXPECT_NE(warnings.find("merged 1 duplicate vertices"), std::string::npos) << warnings;
  EXPECT_NE(warnings.find("duplicate triangles"), std::string::npos) << warnings;
  EXPECT_NE(warnings.find("unreferenced"), std::string::npos) << warnings;
  expectRejected(dup.string() + " --reject", "vertices 1 and 4 are duplicates");
  fs::path dupFace = writeFile("dupface.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nf 1 2 3\nf 2 3 1\n");
  expectRejected(dupFace.string() + " --reject", "triangle 1 duplicates triangle 0");
  fs::path unref = writeFile("unref.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 5 5 5\nf 1 2 3\n");
  EXPECT_EQ(infoJson(unref)["vertices"], 3);
  expectRejected(unref.string() + " --reject", "vertex 3 is not referenced");
  // A duplicated seam (the cube with one side's vertices doubled) closes after merging: a valid closed mesh.
  auto [CV, CF] = tmesh::testing::cubeMesh(3);
  RowMatrixXd V2(CV.rows() * 2, 3);
  V2 << CV, CV;
  RowMatrixXi F2 = CF;
  for (int f = 0; f < CF.rows() / 2; ++f) F2.row(f).array() += int(CV.rows());
  auto closed = infoJson(writeObj("seam.obj", {V2, F2}));
  EXPECT_EQ(closed["vertices"], CV.rows());
  EXPECT_EQ(closed["euler_characteristic"], 2);
  EXPECT_EQ(closed["boundary_loops"], 0);
}

TEST(RobustnessCli, NonFiniteCoordinates) {
  const std::string faces = "f 1 2 3\n";
  for (const char* bad : {"nan", "NaN", "inf", "-inf", "1e400"}) {
    std::string name = std::string("nonfinite_") + (bad[0] == '-' ? "minf" : bad) + ".obj";
    fs::path p = writeFile(name, std::string("v 0 0 0\nv 1 0 0\nv 0 ") + bad + " 0\n" + faces);
    expectRejected(p.string(), "vertex 2");
    fs::path off = writeFile(name + ".off", std::string("OFF\n3 1 0\n0 0 0\n1 0 0\n0 ") + bad + " 0\n3 0 1 2\n");
    expectRejected(off.string(), "vertex 2");
  }
  // A bad vertex before others must not shift the later indices (OpenMesh's OBJ reader skipped the line, so this
  // file was read as a valid triangle on the wrong vertices).
  fs::path shifted = writeFile("shifted.obj", "v 0 0 0\nv 0 nan 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 3 4\n");
  expectRejected(shifted.string(), "vertex 1 has a non-finite coordinate");
  expectRejected(writeFile("short_v.obj", "v 0 0 0\nv 1 0\nv 1 0 0\nv 0 1 0\nf 1 3 4\n").string(),
                 "line 2: vertex 1 needs three numeric coordinates");
}

TEST(RobustnessCli, ScaleInvariance) {
  // Same counts, features and singularities at scale 1, near 1e30 and near 1e-9.
  const std::vector<std::pair<std::string, MeshArrays>> meshes = {
      {"cube", tmesh::testing::cubeMesh(4)},
      {"torus", tmesh::testing::torusMesh(24, 12)},
      {"slab", tmesh::testing::holedSlab(2)},
      {"plate", tmesh::testing::gridPlate(4, 3)}};
  const char* keys[] = {"vertices", "triangles", "edges", "euler_characteristic", "boundary_loops", "components",
                        "genus", "sharp_edges", "feature_edges", "singularities", "index_sum"};
  for (const auto& [name, m] : meshes) {
    auto ref = fieldStats(writeObj(name + "_1.obj", m));
    for (double s : {1.3e30, 1e-9}) {
      std::ostringstream fn;
      fn << name << "_" << s << ".obj";
      auto st = fieldStats(writeObj(fn.str(), scaled(m, s)));
      for (const char* k : keys) EXPECT_EQ(st[k], ref[k]) << name << " at scale " << s << ": " << k;
    }
  }
  // Beyond the supported range (products of cross products would overflow / underflow): rejected, not wrong.
  expectRejected(writeObj("cube_1e40.obj", scaled(tmesh::testing::cubeMesh(2), 1e40)).string(),
                 "coordinates are too large");
  expectRejected(writeObj("cube_1e-35.obj", scaled(tmesh::testing::cubeMesh(2), 1e-35)).string(),
                 "the mesh is too small");
}

TEST(RobustnessCli, NonManifoldAndNonOrientable) {
  // Repaired on a copy by default (each repair a warning), rejected with --reject naming the first element; a
  // non-orientable surface is an error either way.
  auto repairedOrRejected = [](const fs::path& file, const std::string& repaired, const std::string& rejected) {
    std::string warnings;
    infoJson(file, "", &warnings);
    EXPECT_NE(warnings.find(repaired), std::string::npos) << file << ": " << warnings;
    expectRejected(file.string() + " --reject", rejected);
  };
  repairedOrRejected(writeFile("nm_edge.obj", "v 0 0 0\nv 1 0 0\nv .5 1 0\nv .5 -1 0\nv .5 0 1\n"
                                              "f 1 2 3\nf 2 1 4\nf 1 2 5\n"),
                     "split 1 non-manifold edges", "non-manifold edge between vertices 0 and 1");
  repairedOrRejected(writeFile("bowtie.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv -1 0 0\nv -1 -1 0\nf 1 2 3\nf 1 4 5\n"),
                     "split 1 non-manifold vertices", "non-manifold vertex 0");
  // Two cubes sharing one corner vertex (a bowtie on a closed surface): two closed components after the split.
  auto cube = tmesh::testing::cubeMesh(1);
  RowMatrixXd V(2 * cube.first.rows(), 3);
  V << cube.first, (cube.first.array() + 1.0).matrix(); // corner (.5,.5,.5) of the first = (-.5,-.5,-.5)+1
  RowMatrixXi F(2 * cube.second.rows(), 3);
  F << cube.second, (cube.second.array() + int(cube.first.rows())).matrix();
  const fs::path cubes = writeObj("cubes_corner.obj", {V, F});
  repairedOrRejected(cubes, "non-manifold vertices", "are duplicates (same position)"); // merged first
  auto two = infoJson(cubes);
  EXPECT_EQ(two["components"], 2);
  EXPECT_EQ(two["euler_characteristic"], 4);
  repairedOrRejected(writeFile("flipped.obj", "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 4 3\n"),
                     "re-oriented 1 triangles", "inconsistent orientation");
  expectRejected(writeObj("moebius.obj", tmesh::testing::moebiusStrip(16)).string(), "non-orientable");
  expectRejected(writeObj("moebius.obj", tmesh::testing::moebiusStrip(16)).string() + " --reject", "non-orientable");
}

TEST(RobustnessCli, OpenBoundariesWithCorners) {
  // Square plate: 4 convex corners, index 1/4 each.
  auto square = fieldStats(writeObj("square.obj", tmesh::testing::gridPlate(6, 6)));
  EXPECT_EQ(square["boundary_loops"], 1);
  EXPECT_EQ(square["euler_characteristic"], 1);
  EXPECT_EQ(square["singularities"], 4) << "the four corners of the square";
  // L-shaped plate: 5 convex corners and a reflex one.
  auto [V, F] = tmesh::testing::gridPlate(4, 4);
  std::vector<int> keep;
  for (int f = 0; f < F.rows(); ++f) {
    Eigen::Vector3d c = (V.row(F(f, 0)) + V.row(F(f, 1)) + V.row(F(f, 2))) / 3.0;
    if (!(c.x() > 2 && c.y() > 2)) keep.push_back(f);
  }
  RowMatrixXi FL(keep.size(), 3);
  for (size_t i = 0; i < keep.size(); ++i) FL.row(i) = F.row(keep[i]);
  std::string warnings;
  auto shape = infoJson(writeObj("lshape.obj", {V, FL}), "", &warnings);
  EXPECT_EQ(shape["vertices"], 25 - 4) << "the four vertices inside the removed quadrant are unreferenced";
  auto l = fieldStats(writeObj("lshape.obj", {V, FL}));
  EXPECT_EQ(l["euler_characteristic"], 1);
  EXPECT_EQ(l["singularities"], 6) << "five convex corners and one reflex corner";
  // Open cylinder: two boundary loops, no corners, chi = 0.
  auto [TV, TF] = tmesh::testing::torusMesh(16, 8);
  std::vector<int> band;
  for (int f = 0; f < TF.rows(); ++f)
    if (f / (2 * 8) < 8) band.push_back(f); // half of the torus: a bent tube
  RowMatrixXi FB(band.size(), 3);
  for (size_t i = 0; i < band.size(); ++i) FB.row(i) = TF.row(band[i]);
  auto tube = fieldStats(writeObj("tube.obj", {TV, FB}));
  EXPECT_EQ(tube["boundary_loops"], 2);
  EXPECT_EQ(tube["euler_characteristic"], 0);
}

TEST(RobustnessCli, ManyComponentsAndHighGenus) {
  auto many = fieldStats(writeObj("many.obj", copies(tmesh::testing::cubeMesh(1), 60, 2.0)));
  EXPECT_EQ(many["components"], 60);
  EXPECT_EQ(many["euler_characteristic"], 120);
  EXPECT_EQ(many["singularities"], 60 * 8) << "8 corners per cube";
  for (int holes : {5, 7}) {
    auto slab = fieldStats(writeObj("slab" + std::to_string(holes) + ".obj", tmesh::testing::holedSlab(holes)));
    EXPECT_EQ(slab["genus"], holes);
    EXPECT_EQ(slab["components"], 1);
    EXPECT_EQ(slab["boundary_loops"], 0);
    EXPECT_EQ(slab["euler_characteristic"], 2 - 2 * holes);
  }
  // A chain of 6 tori, each a separate component, plus a genus-5 slab: genus adds up per component.
  auto tori = fieldStats(writeObj("tori.obj", copies(tmesh::testing::torusMesh(16, 8), 6, 3.0)));
  EXPECT_EQ(tori["components"], 6);
  EXPECT_EQ(tori["genus"], 6);
  EXPECT_EQ(tori["euler_characteristic"], 0);
}

TEST(RobustnessCli, ElongatedThinShapes) {
  // A 1000 x 1 x 0.001 box, coarsely triangulated (triangles with aspect ratio 1e6).
  MeshArrays box = tmesh::testing::cubeMesh(1);
  box.first.col(0) *= 1000.0;
  box.first.col(2) *= 0.001;
  auto b = fieldStats(writeObj("thinbox.obj", box), "--remesh never");
  EXPECT_EQ(b["euler_characteristic"], 2);
  EXPECT_EQ(b["refinement_levels"], 4) << "12 triangles are refined to 3072";
  EXPECT_EQ(b["feature_edges"], 12 * 16) << "each of the 12 box edges split into 16";
  auto unrefined = fieldStats(writeObj("thinbox.obj", box), "--min-triangles 0 --remesh never");
  EXPECT_EQ(unrefined["feature_edges"], 12);
  // By default its needles are remeshed (bounded by the curve length: about 20000 triangles, not millions).
  auto remeshed = fieldStats(writeObj("thinbox.obj", box));
  EXPECT_EQ(remeshed["remeshed"], true);
  EXPECT_EQ(remeshed["refinement_levels"], 0);
  EXPECT_LT(remeshed["refined_triangles"].get<int>(), 100000);
  // A long thin tube (radius 1e-3, length 10), well-shaped triangles along it.
  auto [V, F] = tmesh::testing::torusMesh(400, 6, 10.0, 1e-3);
  auto t = fieldStats(writeObj("thintorus.obj", {V, F}));
  EXPECT_EQ(t["genus"], 1);
}

TEST(RobustnessCli, MalformedAndTruncatedFiles) {
  // OBJ
  expectRejected(writeFile("range.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n").string(), "vertex");
  expectRejected(writeFile("negrange.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf -5 1 2\n").string(), "cannot read");
  expectRejected(writeFile("zero.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n").string(), "cannot read");
  expectRejected(writeFile("letters.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf a b c\n").string(), "cannot read");
  expectRejected(writeFile("shortv.obj", "v 0 0 0\nv 1 0\nv 0 1 0\nf 1 2 3\n").string(), "cannot read");
  expectRejected(writeFile("twoface.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n").string(), "corners");
  expectRejected(writeFile("binary.obj", std::string("\x00\x01\x02\xff\xfe v f", 10)).string(), "cannot read");
  // OFF
  expectRejected(writeFile("trunc.off", "OFF\n3 1 0\n0 0 0\n1 0\n").string(), "truncated");
  expectRejected(writeFile("truncf.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1\n").string(), "fewer than 3");
  expectRejected(writeFile("range.off", "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n").string(),
                 "references vertex 7");
  expectRejected(writeFile("counts.off", "OFF\n-3 1 0\n").string(), "malformed counts");
  expectRejected(writeFile("huge.off", "OFF\n2000000000 2000000000 0\n0 0 0\n").string(), "truncated");
  expectRejected(writeFile("nooff.off", "PLY\n3 1 0\n").string(), "not an ASCII OFF");
  // PLY
  const std::string plyHeader = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
                                "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n";
  EXPECT_EQ(runCli("info " + writeFile("ok.ply", plyHeader + "0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n").string()).code, 0);
  expectRejected(writeFile("trunc.ply", plyHeader + "0 0 0\n1 0 0\n").string(), "cannot read");
  expectRejected(writeFile("range.ply", plyHeader + "0 0 0\n1 0 0\n0 1 0\n3 0 1 5\n").string(), "vertex 5");
  expectRejected(writeFile("header.ply", "ply\nformat ascii 1.0\nelement vertex 3\n").string(), "cannot read");
  const std::string binHeader = "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
                                "property float y\nproperty float z\nelement face 1\n"
                                "property list uchar int vertex_indices\nend_header\n";
  expectRejected(writeFile("trunc_bin.ply", binHeader + std::string(20, '\0')).string(), "cannot read");
  // STL
  expectRejected(writeFile("trunc.stl", "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0")
                     .string(),
                 "cannot read");
  std::string binStl(80, '\0');
  binStl += std::string("\x05\x00\x00\x00", 4) + std::string(30, '\0'); // claims 5 triangles, holds 0.6
  expectRejected(writeFile("trunc_bin.stl", binStl).string(), "cannot read");
}

namespace {

/// Appends scalars to a binary PLY body in the given byte order.
struct PlyBytes {
  bool bigEndian = false;
  std::string bytes;
  template <class T> PlyBytes& put(T v) {
    char b[sizeof(T)];
    std::memcpy(b, &v, sizeof(T));
    if (bigEndian) std::reverse(b, b + sizeof(T));
    bytes.append(b, sizeof(T));
    return *this;
  }
};

/// The single triangle (0,0,0) (1,0,0) (0,1,0) as a binary little-endian PLY: header + 3 x 12 + 13 bytes.
const std::string kPlyTriHeader = "ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\n"
                                  "property float y\nproperty float z\nelement face 1\n"
                                  "property list uchar int vertex_indices\nend_header\n";
std::string plyTriBody() {
  PlyBytes b;
  for (float c : {0.f, 0.f, 0.f, 1.f, 0.f, 0.f, 0.f, 1.f, 0.f})
    b.put(c);
  b.put(uint8_t(3)).put(int32_t(0)).put(int32_t(1)).put(int32_t(2));
  return b.bytes;
}

/// `info --json` statistics without the timings.
nlohmann::json infoCounts(const fs::path& file) {
  nlohmann::json s = infoJson(file);
  s.erase("seconds");
  s.erase("peak_rss_mb");
  return s;
}

} // namespace

// The file found by scripts/fuzz.sh 300: a binary PLY whose format line is garbled; OpenMesh's PLY reader died with
// SIGSEGV in can_u_read (exit 139). PLY is read by our own reader now, which rejects the header.
TEST(RobustnessCli, GarbledPlyHeaderFromTheFuzzerIsRejected) {
  const fs::path p = fs::path(TMESH_SHARED_MESHES) / "bad" / "ply_header_segv.ply";
  if (!fs::exists(p)) GTEST_SKIP() << "not found: " << p;
  expectRejected(p.string(), "garbled header");
  expectRejected(p.string(), "line 2 of the PLY header");
}

TEST(RobustnessCli, MalformedPlyHeaders) {
  const std::string body = plyTriBody();
  ASSERT_EQ(runCli("info " + writeFile("tri_bin.ply", kPlyTriHeader + body).string()).code, 0);
  auto header = [&](const std::string& from, const std::string& to) {
    std::string h = kPlyTriHeader;
    const size_t at = h.find(from);
    EXPECT_NE(at, std::string::npos) << from;
    return h.replace(at, from.size(), to);
  };
  struct Case {
    const char* name;
    std::string bytes;
    const char* needle;
  };
  const Case cases[] = {
      // the fuzzer's kind: non-text bytes in the format line, swallowing the next line's start
      {"garbled_format", header("1.0\nel", std::string("1.\xd0\xf5\x9a\x9c", 6)) + body, "garbled header"},
      {"nul_in_header", header("vertex 3", std::string("vertex\0 3", 9)) + body, "garbled header"},
      {"format_version", header("1.0", "2.0") + body, "unsupported format"},
      {"format_name", header("binary_little_endian", "binary_middle_endian") + body, "unsupported format"},
      {"no_format", header("format binary_little_endian 1.0\n", "") + body, "before the format line"},
      {"type", header("float y", "flaot y") + body, "unknown type"},
      {"list_float_count", header("list uchar int", "list float int") + body, "integer count type"},
      {"list_float_items", header("list uchar int", "list uchar float") + body, "integer item type"},
      {"count_word", header("vertex 3", "vertex three") + body, "malformed PLY element line"},
      {"count_negative", header("vertex 3", "vertex -3") + body, "malformed PLY element line"},
      {"keyword", header("element face", "elemnt face") + body, "unknown keyword"},
      {"property_first",
       header("format binary_little_endian 1.0\n", "format binary_little_endian 1.0\nproperty float w\n") + body,
       "before any element"},
      {"no_z", header("property float z\n", "") + body, "no x, y and z"},
      {"no_indices", header("vertex_indices", "vertex_ids") + body, "no vertex_indices"},
      {"no_end_header", header("end_header\n", "") + body, "end_header"},
      {"huge_count", header("vertex 3", "vertex 2000000000") + body, "truncated"},
      {"truncated", kPlyTriHeader + body.substr(0, body.size() - 3), "face 0 of 1 (truncated"},
      {"trailing", kPlyTriHeader + body + "garbage", "follow the last element"},
      {"huge_list", header("list uchar int", "list uint int") + body, "truncated"},
  };
  for (const auto& c : cases)
    expectRejected(writeFile(std::string("bad_") + c.name + ".ply", c.bytes).string(), c.needle);
}

TEST(RobustnessCli, ValidPlyFilesReadAsTheirObj) {
  // a torus with coordinates exactly representable as floats, so every format holds the same numbers
  auto [V, F] = tmesh::testing::torusMesh(12, 8);
  V = V.cast<float>().cast<double>();
  const fs::path obj = writeObj("ply_ref.obj", {V, F});
  const std::string nv = std::to_string(V.rows()), nf = std::to_string(F.rows());
  std::ostringstream ascii;
  ascii << std::setprecision(17) << "ply\r\nformat ascii 1.0\r\ncomment written by the test\r\nelement vertex " << nv
        << "\r\nproperty float x\r\nproperty float y\r\nproperty float z\r\nproperty uchar red\r\nelement face " << nf
        << "\r\nproperty list uchar int vertex_indices\r\nend_header\r\n";
  for (int i = 0; i < V.rows(); ++i)
    ascii << V(i, 0) << " " << V(i, 1) << " " << V(i, 2) << " 255\n";
  for (int f = 0; f < F.rows(); ++f)
    ascii << "3 " << F(f, 0) << " " << F(f, 1) << " " << F(f, 2) << "\n";
  // little endian: floats, normals and a colour per vertex, a flag per face, an edge element after the faces
  PlyBytes le;
  for (int i = 0; i < V.rows(); ++i) {
    le.put(float(V(i, 0))).put(float(V(i, 1))).put(float(V(i, 2)));
    le.put(0.f).put(0.f).put(1.f).put(uint8_t(1)).put(uint8_t(2)).put(uint8_t(3));
  }
  for (int f = 0; f < F.rows(); ++f)
    le.put(uint8_t(3)).put(int32_t(F(f, 0))).put(int32_t(F(f, 1))).put(int32_t(F(f, 2))).put(uint8_t(7));
  le.put(int32_t(0)).put(int32_t(1));
  const std::string leHeader = "ply\nformat binary_little_endian 1.0\nobj_info test\nelement vertex " + nv +
                               "\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\n"
                               "property float ny\nproperty float nz\nproperty uchar red\nproperty uchar green\n"
                               "property uchar blue\nelement face " +
                               nf +
                               "\nproperty list uchar int vertex_indices\nproperty uchar flags\nelement edge 1\n"
                               "property int vertex1\nproperty int vertex2\nend_header\n";
  // big endian: doubles in the order z, x, y, uint32 indices (vertex_index), a material element first
  PlyBytes be{true};
  be.put(uint8_t(2)).put(int16_t(-1)).put(int16_t(5));
  for (int i = 0; i < V.rows(); ++i)
    be.put(V(i, 2)).put(V(i, 0)).put(V(i, 1));
  for (int f = 0; f < F.rows(); ++f)
    be.put(uint8_t(3)).put(uint32_t(F(f, 0))).put(uint32_t(F(f, 1))).put(uint32_t(F(f, 2)));
  const std::string beHeader = "ply\nformat binary_big_endian 1.0\nelement material 1\n"
                               "property list uchar short ids\nelement vertex " +
                               nv + "\nproperty double z\nproperty float64 x\nproperty double y\nelement face " + nf +
                               "\nproperty list uint8 uint32 vertex_index\nend_header\n";
  RowMatrixXd V0;
  std::vector<std::vector<int>> P0;
  readMeshFile(obj.string(), V0, P0);
  const nlohmann::json ref = infoCounts(obj);
  EXPECT_EQ(ref["vertices"], V.rows());
  const std::vector<std::pair<std::string, std::string>> files = {
      {"ply_ascii.ply", ascii.str()}, {"ply_le.ply", leHeader + le.bytes}, {"ply_be.ply", beHeader + be.bytes}};
  for (const auto& [name, bytes] : files) {
    const fs::path p = writeFile(name, bytes);
    RowMatrixXd V1;
    std::vector<std::vector<int>> P1;
    readMeshFile(p.string(), V1, P1);
    EXPECT_TRUE(V1.rows() == V0.rows() && V1 == V0) << name << ": other vertices than the OBJ";
    EXPECT_EQ(P1, P0) << name << ": other faces than the OBJ";
    EXPECT_EQ(infoCounts(p), ref) << name;
  }
  // nan in an ASCII PLY now reaches buildMesh's check (OpenMesh's parser said "face 0 has 0 corners")
  expectRejected(writeFile("ply_nan.ply", "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                                          "property float y\nproperty float z\nelement face 1\n"
                                          "property list uchar int vertex_indices\nend_header\n"
                                          "0 0 0\n1 nan 0\n0 1 0\n3 0 1 2\n")
                     .string(),
                 "vertex 1 has a non-finite coordinate");
}

// ---------------------------------------------------------------------------------------------------------------
// Perturbed shared meshes through runPipeline(until field)
// ---------------------------------------------------------------------------------------------------------------

namespace {

/// Moves every vertex by uniform noise in [-a, a]^3, a = 0.1% of the bounding-box diagonal.
RowMatrixXd jitter(const Mesh& m, std::mt19937& rng) {
  std::uniform_real_distribution<double> u(-1.0, 1.0);
  const double a = 1e-3 * m.stats.diagonal;
  RowMatrixXd V = m.V;
  for (int i = 0; i < V.rows(); ++i)
    for (int k = 0; k < 3; ++k) V(i, k) += a * u(rng);
  return V;
}

/// Random edge flips inside a geodesic-ish region of about `regionFaces` faces around a random seed face. A flip is
/// taken when it is topologically valid and keeps both new triangles facing like the old pair (no fold-over), so the
/// surface stays the same while its triangulation changes.
RowMatrixXi flipRegion(const Mesh& m, std::mt19937& rng, int regionFaces) {
  TriMesh om = m.om;
  std::vector<char> inRegion(om.n_faces(), 0);
  std::vector<int> queue = {int(rng() % om.n_faces())};
  inRegion[queue[0]] = 1;
  for (size_t q = 0; q < queue.size() && int(queue.size()) < regionFaces; ++q)
    for (auto g : om.ff_range(om.face_handle(queue[q])))
      if (!inRegion[g.idx()] && int(queue.size()) < regionFaces) inRegion[g.idx()] = 1, queue.push_back(g.idx());
  std::vector<TriMesh::EdgeHandle> edges;
  for (auto e : om.edges())
    if (!om.is_boundary(e) && inRegion[om.face_handle(om.halfedge_handle(e, 0)).idx()] &&
        inRegion[om.face_handle(om.halfedge_handle(e, 1)).idx()])
      edges.push_back(e);
  auto normal = [&](TriMesh::FaceHandle f) {
    auto it = om.cfv_iter(f);
    Eigen::Vector3d a(om.point(*it).data()), b(om.point(*++it).data()), c(om.point(*++it).data());
    return Eigen::Vector3d((b - a).cross(c - a));
  };
  int flips = 0;
  for (int round = 0; round < 3; ++round) {
    std::shuffle(edges.begin(), edges.end(), rng);
    for (auto e : edges) {
      if (!om.is_flip_ok(e)) continue;
      auto h = om.halfedge_handle(e, 0);
      auto f0 = om.face_handle(h), f1 = om.face_handle(om.opposite_halfedge_handle(h));
      const Eigen::Vector3d m0 = normal(f0), m1 = normal(f1);
      const Eigen::Vector3d n = m0.normalized() + m1.normalized();
      const double minArea = std::min(m0.norm(), m1.norm());
      om.flip(e);
      Eigen::Vector3d g0 = normal(om.face_handle(h)), g1 = normal(om.face_handle(om.opposite_halfedge_handle(h)));
      // undo flips that fold the surface or create slivers (flips across collinear grid points on flat regions)
      if (g0.dot(n) <= 0.2 * g0.norm() * n.norm() || g1.dot(n) <= 0.2 * g1.norm() * n.norm() ||
          std::min(g0.norm(), g1.norm()) < 0.05 * minArea)
        om.flip(e);
      else ++flips;
    }
  }
  EXPECT_GT(flips, regionFaces / 10) << "the region was hardly retriangulated";
  RowMatrixXi F(om.n_faces(), 3);
  for (auto f : om.faces()) {
    int k = 0;
    for (auto v : om.fv_range(f)) F(f.idx(), k++) = v.idx();
  }
  return F;
}

void expectFieldOk(const RowMatrixXd& V, const RowMatrixXi& F, const std::string& what) {
  PipelineOptions options;
  options.until = Stage::Field;
  try {
    LayoutResult r = runPipeline(V, F, options);
    ASSERT_TRUE(r.field.has_value()) << what;
    EXPECT_DOUBLE_EQ(r.field->indexSum, r.mesh.stats.eulerCharacteristic) << what;
    int quarters = 0;
    for (const auto& s : r.field->singularities) quarters += s.quarterIndex;
    EXPECT_EQ(quarters, 4 * r.mesh.stats.eulerCharacteristic) << what;
    EXPECT_TRUE(r.field->faceDir.allFinite()) << what;
  } catch (const std::exception& e) {
    ADD_FAILURE() << what << ": " << e.what();
  }
}

} // namespace

TEST(RobustnessShared, PerturbedSharedMeshesKeepPoincareHopf) {
  if (!tmesh::testing::sharedMeshesAvailable()) GTEST_SKIP() << "shared meshes folder not found: " TMESH_SHARED_MESHES;
  // Small meshes get each perturbation on its own; the large ones (> 12k triangles) both at once, to stay fast.
  std::mt19937 rng(12345);
  for (const auto& name : tmesh::testing::sharedMeshNames()) {
    Mesh m = tmesh::testing::loadShared(name);
    if (m.numFaces() <= 12000) {
      expectFieldOk(jitter(m, rng), m.F, name + " with 0.1% vertex noise");
      expectFieldOk(m.V, flipRegion(m, rng, 400), name + " with a region retriangulated by flips");
    } else {
      RowMatrixXi F = flipRegion(m, rng, 400);
      expectFieldOk(jitter(m, rng), F, name + " with 0.1% vertex noise and a region retriangulated by flips");
    }
  }
}

/// Hard meshes through the whole pipeline: every shared mesh with 0.1% vertex noise and a region retriangulated by
/// flips must give a valid T-mesh, every triangle in a quad, and no flipped triangle except those the param stage's
/// last resort left out of the fine quads (at most kMaxLeftOutShare; an AlgorithmFailure is a failure of the test, a
/// hang is caught by ctest's timeout). Perturbed fandisk and casting end there: 3 and 4 triangles left out at unit 1,
/// where the whole attempt chain on a grid of half the unit made them fold-free at several times the time.
class RobustnessSharedPipeline : public ::testing::TestWithParam<std::string> {};

TEST_P(RobustnessSharedPipeline, PerturbedMeshGivesValidTMesh) {
  if (!tmesh::testing::sharedMeshesAvailable()) GTEST_SKIP() << "shared meshes folder not found: " TMESH_SHARED_MESHES;
  const std::string name = GetParam();
  std::mt19937 rng(777);
  Mesh m = tmesh::testing::loadShared(name);
  const RowMatrixXi F = flipRegion(m, rng, 400);
  const RowMatrixXd V = jitter(m, rng);
  const LayoutResult r = runPipeline(V, F);
  ASSERT_TRUE(r.param && r.quads && r.tmesh) << name;
  EXPECT_LE(countFlippedTriangles(r.mesh, r.param->uv), r.quads->maskedTriangles) << name;
  EXPECT_LE(r.quads->maskedTriangles, tmesh::detail::kMaxLeftOutShare * r.mesh.numFaces()) << name;
  EXPECT_EQ((r.quads->triangleQuad.array() < 0).count(), 0) << name << ": triangles outside every quad";
  EXPECT_EQ(validateTMesh(*r.quads, *r.tmesh), "") << name;
  std::cerr << "[robustness] " << name << " (perturbed): " << r.tmesh->patches.size() << " patches, "
            << r.param->angleDefectVertices << " fold vertices, " << r.quads->droppedCells << " dropped cells, "
            << r.stats["seconds"].dump() << "\n";
  for (const std::string& w : r.warnings) std::cerr << "[robustness]   " << w.substr(0, 240) << "\n";
}

INSTANTIATE_TEST_SUITE_P(Robustness, RobustnessSharedPipeline,
                         ::testing::ValuesIn(tmesh::testing::sharedMeshParams()),
                         tmesh::testing::sharedMeshTestName);
