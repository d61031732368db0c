// The outputs of a layout: the text report, layout.json and the files of writeLayoutFiles (docs/layout-format.md).
#include "tmesh/pipeline.h"

#include <filesystem>
#include <fstream>
#include <iomanip>
#include <sstream>

namespace tmesh {

std::string formatReport(const LayoutResult& result) {
  std::ostringstream os;
  const MeshStats& s = result.mesh.stats;
  os << "mesh: valid" << (result.warnings.empty() ? "" : " (after repair)") << "\n";
  for (const auto& w : result.warnings) os << "warning: " << w << "\n";
  os << "vertices:             " << s.vertices << "\n"
     << "triangles:            " << s.triangles << "\n"
     << "edges:                " << s.edges << "\n"
     << "boundary loops:       " << s.boundaryLoops << "\n"
     << "components:           " << s.components << "\n"
     << "euler characteristic: " << s.eulerCharacteristic << "\n"
     << "genus:                " << s.genus << "\n"
     << "sharp edges:          " << s.sharpEdges << "\n"
     << "bounding diagonal:    " << s.diagonal << "\n"
     << "mean edge length:     " << s.meanEdgeLength << "\n"
     << "area:                 " << s.area << "\n";
  const auto& st = result.stats;
  auto line = [&](const char* label, const char* key) {
    if (st.contains(key)) os << label << st[key].dump() << "\n";
  };
  line("feature edges:        ", "feature_edges");
  line("singularities:        ", "singularities");
  line("index sum:            ", "index_sum");
  line("flipped triangles:    ", "flipped_triangles");
  line("stiffening iterations:", "stiffening_iterations");
  if (st.contains("param_attempts") && st["param_attempts"].size() > 1) {
    os << "param attempts:       ";
    const char* sep = "";
    for (const auto& a : st["param_attempts"]) {
      os << sep << a["name"].get<std::string>() << " (" << a["flips_after_rounding"].get<int>() << " -> "
         << a["flipped_triangles"].get<int>() + a["degenerate_triangles"].get<int>() << " flips, "
         << a["fold_vertices"].get<int>() << " folds, " << std::fixed << std::setprecision(1)
         << a["seconds"].get<double>() << " s)";
      sep = "; ";
    }
    os << std::defaultfloat << "\n";
  }
  line("seam residual:        ", "seam_residual");
  if (st.contains("align_pairs"))
    os << "singularity alignment: " << st["aligned_pairs"].dump() << " pairs aligned ("
       << st["align_constraints"].dump() << " constraints, " << st["align_redundant"].dump() << " redundant, of "
       << st["align_pairs"].dump() << " adjacent pairs; " << st["align_solves"].dump() << " solves"
       << (st["align_applied"].get<bool>() ? "" : ", not applied") << ")\n";
  line("fine quads:           ", "fine_quads");
  line("initial patches:      ", "initial_patches");
  line("patches:              ", "patches");
  line("T-mesh vertices:      ", "tmesh_vertices");
  line("T-joints:             ", "t_joints");
  line("fit L2 / diagonal:    ", "fit_l2");
  line("fit Linf / diagonal:  ", "fit_linf");
  if (st.contains("seconds")) {
    os << "seconds:";
    for (auto it = st["seconds"].begin(); it != st["seconds"].end(); ++it)
      os << " " << it.key() << "=" << std::fixed << std::setprecision(3) << it.value().get<double>();
    os << "\n";
  }
  return os.str();
}

nlohmann::ordered_json layoutJson(const LayoutResult& result) {
  nlohmann::ordered_json j;
  j["format"] = "tmesh-layout";
  j["version"] = 1;
  nlohmann::ordered_json stages = nlohmann::ordered_json::array();
  for (Stage s : result.stagesRun) stages.push_back(stageName(s));
  j["stages"] = stages;
  j["stats"] = result.stats;
  j["warnings"] = result.warnings;
  const Mesh& mesh = result.mesh;
  if (result.refinement) {
    // Every id below is of the refined mesh (refined.obj); triangle_origin maps its triangles to the input's.
    j["refinement"] = {{"levels", result.refinement->levels},
                       {"remeshed", result.refinement->remeshed},
                       {"edge_length", result.refinement->edgeLength},
                       {"vertices", result.refinement->V.rows()},
                       {"triangles", result.refinement->F.rows()},
                       {"triangle_origin", result.refinement->faceOrigin}};
  }
  if (result.features) {
    // Feature edges as vertex pairs in the caller's numbering.
    nlohmann::ordered_json edges = nlohmann::ordered_json::array();
    for (int e : result.features->featureEdges) {
      auto h = mesh.om.halfedge_handle(mesh.om.edge_handle(e), 0);
      edges.push_back({mesh.vertexOrigin[mesh.om.from_vertex_handle(h).idx()],
                       mesh.vertexOrigin[mesh.om.to_vertex_handle(h).idx()]});
    }
    j["feature_edges"] = edges;
  }
  if (result.field) {
    nlohmann::ordered_json sing = nlohmann::ordered_json::array();
    for (const auto& s : result.field->singularities) {
      const auto p = mesh.V.row(s.vertex);
      sing.push_back({{"vertex", mesh.vertexOrigin[s.vertex]},
                      {"index", s.quarterIndex / 4.0},
                      {"position", {p(0), p(1), p(2)}}});
    }
    j["singularities"] = sing;
  }
  if (result.alignment) {
    // The singularity adjacency graph (Section 6), cones in the caller's vertex numbering.
    nlohmann::ordered_json pairs = nlohmann::ordered_json::array();
    for (const SingularPair& p : result.alignment->pairs)
      pairs.push_back({{"from", mesh.vertexOrigin[p.from]},
                       {"to", mesh.vertexOrigin[p.to]},
                       {"mismatch", p.mismatch},
                       {"distance", p.distance},
                       {"selected", p.selected},
                       {"dropped", p.dropped}});
    j["singularity_pairs"] = pairs;
  }
  if (result.tmesh) {
    auto t = tmeshJson(*result.tmesh);
    nlohmann::ordered_json tm = nlohmann::ordered_json::object();
    for (auto it = t.begin(); it != t.end(); ++it)
      if (it.key() != "patches") tm[it.key()] = it.value();
    j["tmesh"] = tm;
    j["patches"] = t.contains("patches") ? t["patches"] : nlohmann::ordered_json::array();
    if (result.patchError.size() == j["patches"].size())
      for (size_t p = 0; p < result.patchError.size(); ++p) j["patches"][p]["error"] = result.patchError[p];
  }
  if (result.fit) {
    const SurfaceFit& fit = *result.fit;
    nlohmann::ordered_json cp = nlohmann::ordered_json::array();
    for (int v = 0; v < fit.controlPoints.rows(); ++v)
      cp.push_back({fit.controlPoints(v, 0), fit.controlPoints(v, 1), fit.controlPoints(v, 2)});
    nlohmann::ordered_json creases = nlohmann::ordered_json::array();
    for (const auto& c : fit.creases) creases.push_back({c[0], c[1]});
    j["fit"] = {{"l2", fit.l2}, {"linf", fit.linf}, {"samples", fit.samples}, {"control_points", cp},
                {"faces", fit.controlFaces}, {"face_patch", fit.controlFacePatch}, {"creases", creases}};
  }
  if (result.trianglePatches) {
    // Per input triangle (caller's numbering): patch holding its centroid and its corners' patch-local (s, t).
    const auto& tp = *result.trianglePatches;
    int inputTriangles = 0;
    for (int o : mesh.faceOrigin) inputTriangles = std::max(inputTriangles, o + 1);
    nlohmann::ordered_json tris = nlohmann::ordered_json::array();
    std::vector<int> meshFace(inputTriangles, -1);
    for (int f = 0; f < mesh.numFaces(); ++f) meshFace[mesh.faceOrigin[f]] = f;
    for (int t = 0; t < inputTriangles; ++t) {
      int f = meshFace[t];
      if (f < 0) {
        tris.push_back({{"patch", -1}});
        continue;
      }
      nlohmann::ordered_json st = nlohmann::ordered_json::array();
      for (int k = 0; k < 3; ++k) st.push_back({tp.st(3 * f + k, 0), tp.st(3 * f + k, 1)});
      tris.push_back({{"patch", tp.patch[f]}, {"st", st}});
    }
    j["triangles"] = tris;
  }
  return j;
}

namespace {

void writeParamObj(const Mesh& mesh, const Parametrization& param, const std::string& path) {
  std::ofstream out(path);
  TMESH_REQUIRE(out, "cannot write '" << path << "'");
  out << "# input mesh with the global parametrization as per-corner UVs (parametric units)\n";
  out << std::setprecision(17);
  // Vertices and triangles in the caller's order (buildMesh may have re-indexed them; repair only drops or merges).
  auto byOrigin = [](const std::vector<int>& origin) {
    std::vector<int> order(origin.size());
    std::iota(order.begin(), order.end(), 0);
    std::sort(order.begin(), order.end(), [&](int a, int b) { return origin[a] < origin[b]; });
    return order;
  };
  const std::vector<int> vertices = byOrigin(mesh.vertexOrigin), faces = byOrigin(mesh.faceOrigin);
  std::vector<int> written(vertices.size());
  for (size_t i = 0; i < vertices.size(); ++i) {
    const int v = vertices[i];
    written[v] = int(i) + 1;
    out << "v " << mesh.V(v, 0) << " " << mesh.V(v, 1) << " " << mesh.V(v, 2) << "\n";
  }
  for (int f : faces)
    for (int k = 0; k < 3; ++k) out << "vt " << param.uv(3 * f + k, 0) << " " << param.uv(3 * f + k, 1) << "\n";
  for (size_t i = 0; i < faces.size(); ++i) {
    out << "f";
    for (int k = 0; k < 3; ++k) out << " " << written[mesh.F(faces[i], k)] << "/" << 3 * i + k + 1;
    out << "\n";
  }
  TMESH_CHECK(out.good(), "writing " << path << " failed");
}

void writeFitObjs(const SurfaceFit& fit, const std::string& controlPath, const std::string& previewPath) {
  {
    std::ofstream out(controlPath);
    TMESH_REQUIRE(out, "cannot write '" << controlPath << "'");
    out << "# fitted control mesh: one polygon per patch (T-joints included); Catmull-Clark with the creases below\n"
        << std::setprecision(17);
    for (const auto& c : fit.creases) out << "# crease " << c[0] + 1 << " " << c[1] + 1 << "\n";
    for (int v = 0; v < fit.controlPoints.rows(); ++v)
      out << "v " << fit.controlPoints(v, 0) << " " << fit.controlPoints(v, 1) << " " << fit.controlPoints(v, 2) << "\n";
    for (const auto& f : fit.controlFaces) {
      out << "f";
      for (int v : f) out << " " << v + 1;
      out << "\n";
    }
    TMESH_CHECK(out.good(), "writing " << controlPath << " failed");
  }
  if (fit.previewQ.rows() == 0) return;
  std::ofstream out(previewPath);
  TMESH_REQUIRE(out, "cannot write '" << previewPath << "'");
  out << "# fitted surface: the control mesh refined uniformly, vertices on its limit surface; g patch_N\n"
      << std::setprecision(17);
  for (int v = 0; v < fit.previewV.rows(); ++v)
    out << "v " << fit.previewV(v, 0) << " " << fit.previewV(v, 1) << " " << fit.previewV(v, 2) << "\n";
  int group = -1;
  for (int q = 0; q < fit.previewQ.rows(); ++q) {
    if (fit.previewPatch[q] != group) out << "g patch_" << (group = fit.previewPatch[q]) << "\n";
    out << "f " << fit.previewQ(q, 0) + 1 << " " << fit.previewQ(q, 1) + 1 << " " << fit.previewQ(q, 2) + 1 << " "
        << fit.previewQ(q, 3) + 1 << "\n";
  }
  TMESH_CHECK(out.good(), "writing " << previewPath << " failed");
}

void writeQuadsObj(const QuadMesh& quads, const std::string& path) {
  std::ofstream out(path);
  TMESH_REQUIRE(out, "cannot write '" << path << "'");
  out << "# fine integer-grid quad mesh\n" << std::setprecision(17);
  for (int v = 0; v < quads.V.rows(); ++v)
    out << "v " << quads.V(v, 0) << " " << quads.V(v, 1) << " " << quads.V(v, 2) << "\n";
  for (int q = 0; q < quads.Q.rows(); ++q)
    out << "f " << quads.Q(q, 0) + 1 << " " << quads.Q(q, 1) + 1 << " " << quads.Q(q, 2) + 1 << " "
        << quads.Q(q, 3) + 1 << "\n";
  TMESH_CHECK(out.good(), "writing " << path << " failed");
}

} // namespace

void writeLayoutFiles(const LayoutResult& result, const std::string& directory) {
  namespace fs = std::filesystem;
  std::error_code ec;
  fs::create_directories(directory, ec);
  TMESH_REQUIRE(!ec && fs::is_directory(directory), "cannot create output folder '" << directory << "'");
  std::ofstream out(fs::path(directory) / "layout.json");
  TMESH_REQUIRE(out, "cannot write '" << (fs::path(directory) / "layout.json").string() << "'");
  out << layoutJson(result).dump(1) << "\n";
  TMESH_CHECK(out.good(), "writing layout.json failed");
  const fs::path dir(directory);
  if (result.refinement) {
    std::ofstream obj(dir / "refined.obj");
    TMESH_REQUIRE(obj, "cannot write '" << (dir / "refined.obj").string() << "'");
    obj << "# the refined mesh that every triangle and vertex id of layout.json refers to\n" << std::setprecision(17);
    const Refinement& r = *result.refinement;
    for (int v = 0; v < r.V.rows(); ++v) obj << "v " << r.V(v, 0) << " " << r.V(v, 1) << " " << r.V(v, 2) << "\n";
    for (int f = 0; f < r.F.rows(); ++f)
      obj << "f " << r.F(f, 0) + 1 << " " << r.F(f, 1) + 1 << " " << r.F(f, 2) + 1 << "\n";
    TMESH_CHECK(obj.good(), "writing refined.obj failed");
  }
  if (result.param) writeParamObj(result.mesh, *result.param, (dir / "param.obj").string());
  if (result.quads) writeQuadsObj(*result.quads, (dir / "quads.obj").string());
  if (result.tmesh) {
    writePatchesObj(*result.quads, *result.tmesh, (dir / "patches.obj").string());
    writeTMeshObj(*result.tmesh, (dir / "tmesh.obj").string());
  }
  if (result.fit) writeFitObjs(*result.fit, (dir / "fit_control.obj").string(), (dir / "fit.obj").string());
}

} // namespace tmesh
