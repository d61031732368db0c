// Least-squares fit of the Catmull-Clark limit surface of the T-mesh's control mesh (OpenSubdiv Far) to the fine
// quads' surface points.
#include "tmesh/surface_fit.h"

#include "detail/trace.h"

#include "detail/sparse_cholesky.h"

#include <opensubdiv/far/patchMap.h>
#include <opensubdiv/far/patchTableFactory.h>
#include <opensubdiv/far/primvarRefiner.h>
#include <opensubdiv/far/ptexIndices.h>
#include <opensubdiv/far/stencilTable.h>
#include <opensubdiv/far/stencilTableFactory.h>
#include <opensubdiv/far/topologyDescriptor.h>
#include <opensubdiv/far/topologyRefinerFactory.h>

#include <Eigen/SparseCholesky>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <map>
#include <memory>

namespace tmesh {
namespace {

namespace Far = OpenSubdiv::Far;
namespace Sdc = OpenSubdiv::Sdc;

struct Point3 {
  double p[3] = {0, 0, 0};
  void Clear(void* = nullptr) { p[0] = p[1] = p[2] = 0; }
  void AddWithWeight(const Point3& s, double w) {
    p[0] += w * s.p[0];
    p[1] += w * s.p[1];
    p[2] += w * s.p[2];
  }
};

/// The control mesh of a T-mesh: polygons through the patches' boundary loops, creases on feature edges.
struct ControlMesh {
  std::vector<int> vertsPerFace, faceVerts;
  std::vector<int> creasePairs;
  std::vector<float> creaseWeights;
  int numVertices = 0;

  std::unique_ptr<Far::TopologyRefiner> refiner() const {
    Far::TopologyDescriptor desc;
    desc.numVertices = numVertices;
    desc.numFaces = int(vertsPerFace.size());
    desc.numVertsPerFace = vertsPerFace.data();
    desc.vertIndicesPerFace = faceVerts.data();
    desc.numCreases = int(creaseWeights.size());
    desc.creaseVertexIndexPairs = creasePairs.empty() ? nullptr : creasePairs.data();
    desc.creaseWeights = creaseWeights.empty() ? nullptr : creaseWeights.data();
    Sdc::Options sdc;
    sdc.SetVtxBoundaryInterpolation(Sdc::Options::VTX_BOUNDARY_EDGE_AND_CORNER);
    using Factory = Far::TopologyRefinerFactory<Far::TopologyDescriptor>;
    std::unique_ptr<Far::TopologyRefiner> r(
        Factory::Create(desc, Factory::Options(OpenSubdiv::Sdc::SCHEME_CATMARK, sdc)));
    TMESH_CHECK(r, "surface fit: OpenSubdiv rejected the T-mesh's control mesh");
    return r;
  }
};

/// Inverse of the bilinear map of quad (a, b, c, d) (corners at (0,0), (1,0), (1,1), (0,1)); false if p is outside.
bool inverseBilinear(const Eigen::Vector2d& a, const Eigen::Vector2d& b, const Eigen::Vector2d& c,
                     const Eigen::Vector2d& d, const Eigen::Vector2d& p, double& u, double& v) {
  // Newton iterations from the centre; the quads here are convex or have a straight angle at one corner.
  u = v = 0.5;
  for (int it = 0; it < 30; ++it) {
    const Eigen::Vector2d x = (1 - u) * (1 - v) * a + u * (1 - v) * b + u * v * c + (1 - u) * v * d;
    const Eigen::Vector2d du = (1 - v) * (b - a) + v * (c - d);
    const Eigen::Vector2d dv = (1 - u) * (d - a) + u * (c - b);
    Eigen::Matrix2d J;
    J << du, dv;
    const double det = J.determinant();
    if (std::abs(det) < 1e-300) break;
    const Eigen::Vector2d step = J.inverse() * (p - x);
    u += step(0);
    v += step(1);
    if (step.norm() < 1e-13) break;
  }
  const double eps = 1e-6; // Newton converges slowly at a straight-angle corner (a T-joint)
  return u > -eps && u < 1 + eps && v > -eps && v < 1 + eps;
}

// Cells of the sample mapping: per patch, quads of its (s, t) rectangle with the ptex face each maps onto
// (corners in that face's parametric order (0,0), (1,0), (1,1), (0,1)).
struct Cell {
  int ptex;
  std::array<Eigen::Vector2d, 4> corner;
};

/// Limit stencils of the samples (stencil i: the weights of the control points at sample i's limit point), with the
/// accessors of OpenSubdiv's limit stencils.
struct LimitRows {
  std::vector<int> start{0}, index;
  std::vector<double> weight;
  struct Row {
    const int* idx;
    const double* w;
    int n;
    int GetSize() const { return n; }
    const int* GetVertexIndices() const { return idx; }
    const double* GetWeights() const { return w; }
  };
  Row GetLimitStencil(int i) const {
    return {index.data() + start[size_t(i)], weight.data() + start[size_t(i)], start[size_t(i) + 1] - start[size_t(i)]};
  }
  int GetNumStencils() const { return int(start.size()) - 1; }
};
using LimitStencils = LimitRows;

/// Direct evaluation of the limit surface of control points X (point and first derivatives at a ptex face's (u, v)):
/// the refined and local points of the patch table from X, then each patch's basis. Much cheaper per point than
/// building limit stencils, so the closest-point search can take several steps per solve.
class SurfaceEvaluator {
public:
  /// `st`: the stencils of the patch table's points beyond the control points (pointStencils).
  SurfaceEvaluator(const Far::PatchTable& table, const Far::StencilTableReal<double>& st, const RowMatrixXd& X)
      : table_(table), map_(table) {
    const int nc = int(X.rows());
    points_.resize(size_t(nc) + size_t(st.GetNumStencils()));
    for (int v = 0; v < nc; ++v) points_[size_t(v)] = X.row(v).transpose();
    for (int i = 0; i < st.GetNumStencils(); ++i) {
      const auto s = st.GetStencil(Far::Index(i));
      Eigen::Vector3d p = Eigen::Vector3d::Zero();
      for (int j = 0; j < s.GetSize(); ++j) p += s.GetWeights()[j] * X.row(s.GetVertexIndices()[j]).transpose();
      points_[size_t(nc) + size_t(i)] = p;
    }
  }

  /// Point P and derivatives Du, Dv at (u, v) of ptex face `face`; false if no patch covers it.
  bool evaluate(int face, double u, double v, Eigen::Vector3d& P, Eigen::Vector3d& Du, Eigen::Vector3d& Dv) const {
    const Far::PatchTable::PatchHandle* h = map_.FindPatch(face, u, v);
    if (!h) return false;
    double w[32], wu[32], wv[32];
    table_.EvaluateBasis(*h, u, v, w, wu, wv);
    const Far::ConstIndexArray cvs = table_.GetPatchVertices(*h);
    P.setZero(), Du.setZero(), Dv.setZero();
    for (int k = 0; k < cvs.size(); ++k) {
      const Eigen::Vector3d& c = points_[size_t(cvs[k])];
      P += w[k] * c, Du += wu[k] * c, Dv += wv[k] * c;
    }
    return true;
  }

private:
  const Far::PatchTable& table_;
  Far::PatchMap map_;
  std::vector<Eigen::Vector3d> points_;
};

/// Stencils of every point a patch of `table` refers to beyond the control points (the refined vertices of every
/// level of the adaptive refinement, then the local points), in the patch table's order.
std::unique_ptr<const Far::StencilTableReal<double>> pointStencils(const Far::TopologyRefiner& refiner,
                                                                   const Far::PatchTable& table) {
  using StencilFactory = Far::StencilTableFactoryReal<double>;
  StencilFactory::Options so;
  so.generateIntermediateLevels = true;
  so.generateOffsets = true;
  std::unique_ptr<const Far::StencilTableReal<double>> refined(StencilFactory::Create(refiner, so));
  if (const auto* local = table.GetLocalPointStencilTable<double>())
    return std::unique_ptr<const Far::StencilTableReal<double>>(
        StencilFactory::AppendLocalPointStencilTable(refiner, refined.get(), local));
  return refined;
}

void checkFitInputs(const QuadMesh& quads, const TMesh& tm, const FitOptions& options) {
  validate(options);
  TMESH_REQUIRE(int(tm.quadPatch.size()) == quads.Q.rows() && !tm.patches.empty(),
                "surface fit: the T-mesh does not match the quad mesh");
}

/// The steps of fitSurface and the state they hand on, in the order fitSurface calls them.
struct Fitter {
  Fitter(const QuadMesh& quads, const TMesh& tm, const FitOptions& options, const ProgressCallback& progress)
      : quads(quads), tm(tm), options(options), progress(progress), np(int(tm.patches.size())) {}

  const QuadMesh& quads;
  const TMesh& tm;
  const FitOptions& options;
  const ProgressCallback& progress;
  SurfaceFit fit;
  const int np;

  // Control mesh.
  std::vector<int> splitVertex;   // per T-mesh edge: its extra control point (-1: none)
  std::vector<double> splitAt;    // per T-mesh edge: where along it from v0, in fine sides
  int controlPoints = 0;          // of the control mesh: the T-mesh's vertices, then the split points
  ControlMesh cm;
  std::vector<std::vector<Eigen::Vector2d>> loops; // per patch: patch-local positions of its control polygon
  std::vector<std::vector<Cell>> cells;            // per patch
  std::unique_ptr<Far::TopologyRefiner> refiner;
  int nc = 0; // control points

  // Samples.
  // Per ptex face: sample ids and (u, v).
  std::map<int, std::vector<int>> samplesOfPtex;
  std::vector<double> su, sv;
  std::vector<int> sampleVertex;
  int ns = 0;

  // Least squares.
  std::unique_ptr<const Far::PatchTable> patchTable;
  std::unique_ptr<const Far::StencilTableReal<double>> patchPoints; // pointStencils of patchTable
  std::unique_ptr<const Far::PatchMap> patchMap;
  Eigen::SparseMatrix<double> LtL;
  std::vector<int> order;     // stencil index -> sample id
  std::vector<int> orderPtex; // stencil index -> its ptex face
  std::vector<int> samplePtex; // per sample: its ptex face (closest points may move it to a neighbour)
  // All-quad control meshes (level 1): per ptex face and side k (from corner k to k + 1), the face across it and
  // that face's side (-1: boundary). Empty for control meshes with n-gons (closest points stay in their face).
  std::vector<std::array<int, 4>> acrossFace, acrossSide;
  RowMatrixXd target, residual, bestPoints;

  void splitRepeatedEdges();
  void buildControlPolygons();
  void addFeatureCreases();
  void buildCells();
  void cellsOnControlMesh();
  void refineControlMesh();
  void placeSamples();
  void buildPatchTable();
  Eigen::SparseMatrix<double> regularization() const;
  void fitWithParameterCorrections();
  std::unique_ptr<const LimitStencils> limitStencils() const;
  void normalEquations(const LimitStencils& stencils, std::vector<Eigen::Triplet<double>>& tn, RowMatrixXd& rhs) const;
  void solveNormalEquations(const std::vector<Eigen::Triplet<double>>& tn, const RowMatrixXd& rhs);
  RowMatrixXd projectSamples(const SurfaceEvaluator& surface);
  void sidesAcross();
  bool crossSide(int& face, double& u, double& v) const;
  void measureResidual();
  void buildPreview();
};

// ---- control mesh ----
// T-mesh edges that share both end points with another edge (e.g. around a torus) would be one edge to
// OpenSubdiv: they are split in their middle (at the middle fine vertex, or halfway along an edge of one fine side),
// which becomes an extra control point.
void Fitter::splitRepeatedEdges() {
  std::map<std::pair<int, int>, int> pairCount;
  for (const TMeshEdge& e : tm.edges) ++pairCount[{std::min(e.v0, e.v1), std::max(e.v0, e.v1)}];
  splitVertex.assign(tm.edges.size(), -1);
  splitAt.assign(tm.edges.size(), 0);
  controlPoints = int(tm.vertices.size());
  for (size_t i = 0; i < tm.edges.size(); ++i) {
    const TMeshEdge& e = tm.edges[i];
    if (pairCount[{std::min(e.v0, e.v1), std::max(e.v0, e.v1)}] < 2) continue;
    splitVertex[i] = controlPoints++;
    splitAt[i] = e.length >= 2 ? double(e.length / 2) : 0.5 * e.length;
  }
}

// Control polygons through the loops (and the split vertices), with their patch-local positions.
void Fitter::buildControlPolygons() {
  const int nv = controlPoints;
  cm.numVertices = nv;
  loops.resize(np);
  const Eigen::Vector2d dirs[4] = {{1, 0}, {0, 1}, {-1, 0}, {0, -1}};
  for (int p = 0; p < np; ++p) {
    const TMeshPatch& P = tm.patches[p];
    TMESH_CHECK(P.cornerInLoop[0] == 0, "surface fit: a patch's loop does not start at its first corner");
    std::vector<int> face;
    Eigen::Vector2d cur(0, 0);
    size_t i = 0;
    for (int k = 0; k < 4; ++k)
      for (int ei : P.sides[k]) {
        const TMeshEdge& e = tm.edges[ei];
        TMESH_CHECK(i < P.boundaryLoop.size(), "surface fit: loop and sides of patch " << p << " disagree");
        const int start = P.boundaryLoop[i++];
        face.push_back(start);
        loops[p].push_back(cur);
        if (splitVertex[ei] >= 0) {
          const double d = start == e.v0 ? splitAt[ei] : e.length - splitAt[ei];
          face.push_back(splitVertex[ei]);
          loops[p].push_back(cur + d * dirs[k]);
        }
        cur += e.length * dirs[k];
      }
    TMESH_CHECK(i == P.boundaryLoop.size(), "surface fit: loop and sides of patch " << p << " disagree");
    cm.vertsPerFace.push_back(int(face.size()));
    cm.faceVerts.insert(cm.faceVerts.end(), face.begin(), face.end());
    fit.controlFaces.push_back(std::move(face));
  }
}

void Fitter::addFeatureCreases() {
  if (!options.sharpFeatures || !quads.sideIsFeature.size()) return;
  for (const TMeshEdge& e : tm.edges) {
    if (e.patches[0] < 0 || e.patches[1] < 0) continue; // the boundary is interpolated anyway
    bool feature = false;
    for (const FineEdge& fe : e.fineEdges) feature = feature || quads.sideIsFeature(fe.quad, fe.side) != 0;
    if (!feature) continue;
    const int ei = int(&e - tm.edges.data());
    auto crease = [&](int a, int b) {
      cm.creasePairs.push_back(a);
      cm.creasePairs.push_back(b);
      cm.creaseWeights.push_back(Sdc::Crease::SHARPNESS_INFINITE);
      fit.creases.push_back({a, b});
    };
    if (splitVertex[ei] < 0) {
      crease(e.v0, e.v1);
    } else {
      crease(e.v0, splitVertex[ei]);
      crease(splitVertex[ei], e.v1);
    }
  }
}

void Fitter::buildCells() {
  cells.resize(np);
  fit.controlFacePatch.resize(np);
  for (int p = 0; p < np; ++p) fit.controlFacePatch[p] = p;
  if (options.controlLevel == 0) cellsOnControlMesh();
  else refineControlMesh();
  nc = cm.numVertices;
}

/// controlLevel 0: the T-mesh's control mesh is the control mesh.
void Fitter::cellsOnControlMesh() {
  refiner = cm.refiner();
  Far::PtexIndices ptex(*refiner);
  for (int p = 0; p < np; ++p) {
    const auto& loop = loops[p];
    const int n = int(loop.size());
    const TMeshPatch& P = tm.patches[p];
    const int first = ptex.GetFaceId(p);
    if (n == 4) {
      cells[p].push_back({first, {loop[0], loop[1], loop[2], loop[3]}});
      continue;
    }
    // Sub-face k of an n-gon: corner k at (0,0), the midpoint of the edge leaving it at (1,0), the centre at
    // (1,1), the midpoint of the edge entering it at (0,1).
    const Eigen::Vector2d centre(0.5 * P.length, 0.5 * P.width);
    for (int k = 0; k < n; ++k)
      cells[p].push_back({first + k,
                          {loop[k], 0.5 * (loop[k] + loop[(k + 1) % n]), centre,
                           0.5 * (loop[k] + loop[(k + n - 1) % n])}});
  }
}

/// controlLevel 1.
void Fitter::refineControlMesh() {
  // One Catmull-Clark step of the T-mesh's control mesh is the control mesh: every child vertex has a known
  // patch-local position (a loop vertex, the midpoint of a loop edge or the patch centre).
  std::unique_ptr<Far::TopologyRefiner> base = cm.refiner();
  Far::TopologyRefiner::UniformOptions uo(1);
  uo.fullTopologyInLastLevel = true;
  base->RefineUniform(uo);
  const Far::TopologyLevel& l0 = base->GetLevel(0);
  const Far::TopologyLevel& l1 = base->GetLevel(1);
  ControlMesh fine;
  fine.numVertices = l1.GetNumVertices();
  for (int e = 0; e < l1.GetNumEdges(); ++e) {
    // Infinitely sharp interior edges (OpenSubdiv reports boundary edges as infinitely sharp too).
    if (l1.GetEdgeSharpness(e) < Sdc::Crease::SHARPNESS_INFINITE || l1.GetEdgeFaces(e).size() < 2) continue;
    const auto ev = l1.GetEdgeVertices(e);
    fine.creasePairs.push_back(ev[0]);
    fine.creasePairs.push_back(ev[1]);
    fine.creaseWeights.push_back(Sdc::Crease::SHARPNESS_INFINITE);
  }
  fit.controlFaces.clear();
  fit.controlFacePatch.clear();
  std::vector<std::vector<int>> childFaces(np);
  for (int p = 0; p < np; ++p) {
    const auto fv = l0.GetFaceVertices(p);
    const int n = fv.size();
    const auto& loop = loops[p];
    TMESH_CHECK(int(loop.size()) == n, "surface fit: patch " << p << " and its control polygon disagree");
    const TMeshPatch& P = tm.patches[p];
    const Eigen::Vector2d centre(0.5 * P.length, 0.5 * P.width);
    const auto children = l0.GetFaceChildFaces(p);
    TMESH_CHECK(children.size() == n, "surface fit: patch " << p << " has " << children.size() << " child faces");
    for (int k = 0; k < n; ++k) {
      const auto cv = l1.GetFaceVertices(children[k]);
      std::vector<int> face(cv.begin(), cv.end());
      childFaces[p].push_back(int(fit.controlFaces.size()));
      fine.vertsPerFace.push_back(int(face.size()));
      fine.faceVerts.insert(fine.faceVerts.end(), face.begin(), face.end());
      fit.controlFaces.push_back(face);
      fit.controlFacePatch.push_back(p);
      // Positions are per corner of the patch, not per vertex: a patch whose boundary touches itself has a vertex at
      // two corners of its loop (the corpus thingi_129110: a corner and a T-joint of one patch are one vertex), and
      // a vertex on a patch border has the position of the patch being visited.
      const int next = (k + 1) % n, previous = (k + n - 1) % n;
      const std::array<std::pair<int, Eigen::Vector2d>, 4> known = {{
          {l0.GetVertexChildVertex(fv[k]), loop[k]},
          {l0.GetEdgeChildVertex(l0.FindEdge(fv[k], fv[next])), 0.5 * (loop[k] + loop[next])},
          {l0.GetFaceChildVertex(p), centre},
          {l0.GetEdgeChildVertex(l0.FindEdge(fv[previous], fv[k])), 0.5 * (loop[k] + loop[previous])},
      }};
      std::array<Eigen::Vector2d, 4> corner;
      for (int m = 0; m < 4; ++m) {
        const auto it = std::find_if(known.begin(), known.end(), [&](const auto& kv) { return kv.first == cv[m]; });
        TMESH_CHECK(it != known.end(), "surface fit: child face " << k << " of patch " << p
                                                                  << " is not at its corner");
        corner[size_t(m)] = it->second;
      }
      cells[p].push_back({int(fit.controlFaces.size()) - 1, corner});
    }
  }
  fit.creases.clear();
  for (size_t k = 0; k < fine.creaseWeights.size(); ++k)
    fit.creases.push_back({fine.creasePairs[2 * k], fine.creasePairs[2 * k + 1]});
  cm = std::move(fine);
  refiner = cm.refiner();
  Far::PtexIndices ptex(*refiner);
  for (auto& list : cells)
    for (Cell& c : list) c.ptex = ptex.GetFaceId(c.ptex); // all quads: one ptex face each
}

// ---- samples: every fine vertex once, at its patch-local (s, t) ----
void Fitter::placeSamples() {
  const int nqv = int(quads.V.rows());
  std::vector<char> seen(nqv, 0);
  const double cornerA[4] = {0, 1, 1, 0}, cornerB[4] = {0, 0, 1, 1};
  for (int q = 0; q < quads.Q.rows(); ++q) {
    const int p = tm.quadPatch[q].patch;
    if (p < 0) continue;
    for (int c = 0; c < 4; ++c) {
      const int v = quads.Q(q, c);
      if (seen[v]) continue;
      seen[v] = 1;
      const Eigen::Vector2d st = quadToPatch(tm, q, cornerA[c], cornerB[c]);
      int face = -1;
      double u = 0, w = 0;
      for (const Cell& cell : cells[p]) {
        if ((st - cell.corner[0]).norm() < 1e-12) { // at a corner (Newton is slow at a straight-angle corner)
          face = cell.ptex;
          u = w = 0;
          break;
        }
        if (inverseBilinear(cell.corner[0], cell.corner[1], cell.corner[2], cell.corner[3], st, u, w)) {
          face = cell.ptex;
          break;
        }
      }
      if (face < 0) {
        const TMeshPatch& P = tm.patches[p];
        TMESH_TRACE("surface fit: patch " << p << " " << P.length << " x " << P.width << ", quad " << q << " at ("
                                          << tm.quadPatch[q].s << ", " << tm.quadPatch[q].t << ") rotation "
                                          << tm.quadPatch[q].rotation << ", " << cells[p].size() << " cells");
        for (const Cell& cell : cells[p])
          TMESH_TRACE("  cell " << cell.corner[0].transpose() << " | " << cell.corner[1].transpose() << " | "
                                << cell.corner[2].transpose() << " | " << cell.corner[3].transpose());
      }
      TMESH_CHECK(face >= 0, "surface fit: sample (" << st(0) << ", " << st(1) << ") is outside the cells of patch "
                                                     << p);
      u = std::clamp(u, 0.0, 1.0);
      w = std::clamp(w, 0.0, 1.0);
      samplesOfPtex[face].push_back(int(sampleVertex.size()));
      samplePtex.push_back(face);
      sampleVertex.push_back(v);
      su.push_back(u);
      sv.push_back(w);
    }
  }
  ns = int(sampleVertex.size());
  fit.samples = ns;
}

// ---- limit stencils at the samples, in terms of the control points ----
void Fitter::buildPatchTable() {
  // Infinitely sharp creases and corners as exact patches (the default isolates them and only approximates the
  // corners at the isolation level: on the cube 0.047 of the edge length off).
  Far::PatchTableFactory::Options patchOptions(options.isolationLevel);
  patchOptions.useInfSharpPatch = true;
  patchOptions.SetPatchPrecision<double>();
  refiner->RefineAdaptive(patchOptions.GetRefineAdaptiveOptions());
  patchTable.reset(Far::PatchTableFactory::Create(*refiner, patchOptions));
  TMESH_CHECK(patchTable, "surface fit: OpenSubdiv did not build the patch table");
  patchPoints = pointStencils(*refiner, *patchTable);
  patchMap = std::make_unique<const Far::PatchMap>(*patchTable);
}

// Umbrella operator of the control polygons' edges (the regularization).
Eigen::SparseMatrix<double> Fitter::regularization() const {
  std::vector<std::vector<int>> adj(nc);
  for (const auto& loop : fit.controlFaces)
    for (size_t k = 0; k < loop.size(); ++k) {
      const int a = loop[k], b = loop[(k + 1) % loop.size()];
      adj[a].push_back(b);
      adj[b].push_back(a);
    }
  std::vector<Eigen::Triplet<double>> trip;
  for (int v = 0; v < nc; ++v) {
    auto& nb = adj[v];
    std::sort(nb.begin(), nb.end());
    nb.erase(std::unique(nb.begin(), nb.end()), nb.end());
    trip.emplace_back(v, v, 1.0);
    for (int w : nb) trip.emplace_back(v, w, -1.0 / double(nb.size()));
  }
  Eigen::SparseMatrix<double> Lap(nc, nc);
  Lap.setFromTriplets(trip.begin(), trip.end());
  return Lap.transpose() * Lap;
}

void Fitter::fitWithParameterCorrections() {
  sidesAcross();
  double bestSquared = std::numeric_limits<double>::infinity();
  for (int round = 0; round <= options.parameterCorrections; ++round) {
    // Stencil order: the samples grouped by ptex face.
    samplesOfPtex.clear();
    for (int id = 0; id < ns; ++id) samplesOfPtex[samplePtex[id]].push_back(id);
    order.clear(), orderPtex.clear();
    for (const auto& [face, ids] : samplesOfPtex) {
      order.insert(order.end(), ids.begin(), ids.end());
      orderPtex.insert(orderPtex.end(), ids.size(), face);
    }
    target.resize(ns, 3);
    for (int i = 0; i < ns; ++i) target.row(i) = quads.V.row(sampleVertex[order[i]]);
    const std::unique_ptr<const LimitStencils> stencils = limitStencils();
    std::vector<Eigen::Triplet<double>> tn;
    RowMatrixXd rhs = RowMatrixXd::Zero(nc, 3);
    normalEquations(*stencils, tn, rhs);
    solveNormalEquations(tn, rhs);
    // The samples move to their closest points on this surface: the distances measured, and the parameters of the
    // next solve.
    const RowMatrixXd res = projectSamples(SurfaceEvaluator(*patchTable, *patchPoints, fit.controlPoints));
    const double sq = res.squaredNorm();
    if (sq < bestSquared) { // keep the best round
      bestSquared = sq;
      bestPoints = fit.controlPoints;
      residual = res;
    }
    reportProgress(progress, "fit", 0.3 + 0.5 * (round + 1) / (options.parameterCorrections + 1));
  }
  fit.controlPoints = bestPoints;
}

// Limit stencils at the samples' current (u, v), in stencil order: each sample's patch basis composed with the
// stencils of the patch points (control points, refined and local points). The same weights as OpenSubdiv's limit
// stencil factory, without its per-stencil scratch over all vertices (which was most of the fit's time).
std::unique_ptr<const LimitStencils> Fitter::limitStencils() const {
  auto rows = std::make_unique<LimitRows>();
  rows->start.reserve(size_t(ns) + 1);
  std::vector<double> acc(size_t(nc), 0.0);
  std::vector<int> touched;
  double w[32], wu[32], wv[32];
  for (int i = 0; i < ns; ++i) {
    const int id = order[size_t(i)];
    const Far::PatchTable::PatchHandle* h = patchMap->FindPatch(orderPtex[size_t(i)], su[id], sv[id]);
    TMESH_CHECK(h, "surface fit: no patch at a sample");
    patchTable->EvaluateBasis(*h, su[id], sv[id], w, wu, wv);
    const Far::ConstIndexArray cvs = patchTable->GetPatchVertices(*h);
    touched.clear();
    const auto add = [&](int c, double x) {
      if (acc[size_t(c)] == 0) touched.push_back(c);
      acc[size_t(c)] += x;
      if (acc[size_t(c)] == 0) acc[size_t(c)] = 1e-300; // stays touched
    };
    for (int k = 0; k < cvs.size(); ++k) {
      if (w[k] == 0) continue;
      if (cvs[k] < nc) {
        add(cvs[k], w[k]);
        continue;
      }
      const auto st = patchPoints->GetStencil(Far::Index(cvs[k] - nc));
      for (int j = 0; j < st.GetSize(); ++j) add(st.GetVertexIndices()[j], w[k] * st.GetWeights()[j]);
    }
    for (int c : touched) {
      rows->index.push_back(c);
      rows->weight.push_back(acc[size_t(c)]);
      acc[size_t(c)] = 0;
    }
    rows->start.push_back(int(rows->index.size()));
  }
  return rows;
}

// Normal equations straight from the stencils. The samples of one ptex face (consecutive stencils) share most of
// their control points, so each face's block of A^T A is summed densely over the union of its samples' points and
// scattered once: a few triplets per face instead of one per stencil entry and a sparse product of A^T and A
// (which were three quarters of this stage at 754k triangles).
void Fitter::normalEquations(const LimitStencils& stencils, std::vector<Eigen::Triplet<double>>& tn,
                             RowMatrixXd& rhs) const {
  std::vector<int> local(nc, -1), support, li;
  Eigen::MatrixXd block;
  int first = 0;
  for (const auto& group : samplesOfPtex) {
    const int last = first + int(group.second.size());
    support.clear();
    for (int i = first; i < last; ++i) {
      const auto st = stencils.GetLimitStencil(i);
      for (int j = 0; j < st.GetSize(); ++j) {
        const int c = st.GetVertexIndices()[j];
        if (local[c] < 0) local[c] = int(support.size()), support.push_back(c);
      }
    }
    const int k = int(support.size());
    block.setZero(k, k);
    for (int i = first; i < last; ++i) {
      const auto st = stencils.GetLimitStencil(i);
      const int* idx = st.GetVertexIndices();
      const double* w = st.GetWeights();
      const int n = st.GetSize();
      li.resize(size_t(n));
      for (int a = 0; a < n; ++a) li[size_t(a)] = local[idx[a]];
      const double* p = target.data() + 3 * size_t(i);
      for (int a = 0; a < n; ++a) {
        double* r = rhs.data() + 3 * size_t(idx[a]);
        r[0] += w[a] * p[0], r[1] += w[a] * p[1], r[2] += w[a] * p[2];
        double* column = block.data() + size_t(li[size_t(a)]) * size_t(k);
        for (int b = 0; b < n; ++b) column[li[size_t(b)]] += w[a] * w[b];
      }
    }
    for (int b = 0; b < k; ++b)
      for (int a = 0; a < k; ++a)
        if (block(a, b) != 0) tn.emplace_back(support[a], support[b], block(a, b));
    for (int c : support) local[c] = -1;
    first = last;
  }
}

// Least squares: (A^T A + lambda L^T L) X = A^T P.
void Fitter::solveNormalEquations(const std::vector<Eigen::Triplet<double>>& tn, const RowMatrixXd& rhs) {
  Eigen::SparseMatrix<double> N(nc, nc);
  N.setFromTriplets(tn.begin(), tn.end());
  const double scale = N.diagonal().sum() / std::max(nc, 1);
  N += (options.smoothing * scale) * LtL;
  detail::SparseCholesky<Eigen::SimplicialLLT<Eigen::SparseMatrix<double>>> solver;
  TMESH_CHECK(solver.compute(N), "surface fit: the normal equations are not positive definite ("
                                     << nc << " control points)");
  fit.controlPoints.resize(nc, 3);
  for (int c = 0; c < 3; ++c) {
    const Eigen::VectorXd x = solver.solve(rhs.col(c));
    TMESH_CHECK(x.allFinite(), "surface fit: the solve gave non-finite control points");
    fit.controlPoints.col(c) = x;
  }
}

// Sides across (all-quad control meshes): side k of face f runs from its corner k to k + 1; the face across has
// the same side reversed.
void Fitter::sidesAcross() {
  acrossFace.clear(), acrossSide.clear();
  for (const auto& face : fit.controlFaces)
    if (face.size() != 4) return;
  const int nf = int(fit.controlFaces.size());
  acrossFace.assign(nf, {-1, -1, -1, -1});
  acrossSide.assign(nf, {-1, -1, -1, -1});
  std::map<std::pair<int, int>, std::pair<int, int>> sideOf; // directed (a, b) -> (face, side)
  for (int f = 0; f < nf; ++f)
    for (int k = 0; k < 4; ++k) sideOf[{fit.controlFaces[f][k], fit.controlFaces[f][(k + 1) % 4]}] = {f, k};
  for (int f = 0; f < nf; ++f)
    for (int k = 0; k < 4; ++k) {
      const auto it = sideOf.find({fit.controlFaces[f][(k + 1) % 4], fit.controlFaces[f][k]});
      if (it != sideOf.end()) acrossFace[f][k] = it->second.first, acrossSide[f][k] = it->second.second;
    }
}

// (u, v) outside face `face` across exactly one side: the same point in the face across that side (t along the
// side, d the depth inside: side 0 is v = 0, 1 is u = 1, 2 is v = 1, 3 is u = 0, each from corner k to k + 1). False
// (nothing changed) inside, past a corner, or across the boundary.
bool Fitter::crossSide(int& face, double& u, double& v) const {
  if (acrossFace.empty()) return false;
  const bool outU = u < 0 || u > 1, outV = v < 0 || v > 1;
  if (outU == outV) return false;
  const int k = v < 0 ? 0 : u > 1 ? 1 : v > 1 ? 2 : 3;
  const int g = acrossFace[face][k], m = acrossSide[face][k];
  if (g < 0) return false;
  const double t[4] = {u, v, 1 - u, 1 - v}, d[4] = {v, 1 - u, 1 - v, u};
  const double tg = 1 - t[k], dg = -d[k];
  const double ug[4] = {tg, 1 - dg, 1 - tg, dg}, vg[4] = {dg, tg, 1 - dg, 1 - tg};
  face = g, u = std::clamp(ug[m], 0.0, 1.0), v = std::clamp(vg[m], 0.0, 1.0);
  return true;
}

// Closest points: every sample's (u, v) moves to the closest point of the surface (Gauss-Newton steps, halved
// until the distance drops; at most kProjectionSteps), across a side into the face beyond on all-quad control
// meshes, else within its ptex face; the residuals (surface point minus sample, in stencil order) at the new
// parameters are returned.
RowMatrixXd Fitter::projectSamples(const SurfaceEvaluator& surface) {
  constexpr int kProjectionSteps = 8;
  RowMatrixXd res(ns, 3);
  for (int i = 0; i < ns; ++i) {
    const int id = order[i];
    int& face = samplePtex[id];
    const Eigen::Vector3d x = target.row(i).transpose();
    Eigen::Vector3d P, Du, Dv, Q, Qu, Qv;
    TMESH_CHECK(surface.evaluate(face, su[id], sv[id], P, Du, Dv), "surface fit: no patch at a sample");
    double d2 = (P - x).squaredNorm();
    for (int it = 0; it < kProjectionSteps; ++it) {
      Eigen::Matrix<double, 3, 2> J;
      J << Du, Dv;
      const Eigen::Matrix2d JtJ = J.transpose() * J;
      if (!(std::abs(JtJ.determinant()) > 1e-24 * std::max(1.0, JtJ.squaredNorm()))) break;
      const Eigen::Vector2d step = JtJ.ldlt().solve(-J.transpose() * (P - x));
      if (!step.allFinite() || step.norm() < 1e-12) break;
      bool moved = false;
      for (double t = 1; t > 1.0 / 16 && !moved; t *= 0.5) {
        int f = face;
        double u = su[id] + t * step(0), v = sv[id] + t * step(1);
        if (!crossSide(f, u, v)) u = std::clamp(u, 0.0, 1.0), v = std::clamp(v, 0.0, 1.0);
        if (!surface.evaluate(f, u, v, Q, Qu, Qv)) break;
        const double q2 = (Q - x).squaredNorm();
        if (q2 < d2) face = f, su[id] = u, sv[id] = v, P = Q, Du = Qu, Dv = Qv, d2 = q2, moved = true;
      }
      if (!moved) break;
    }
    res.row(i) = (P - x).transpose();
  }
  return res;
}

void Fitter::measureResidual() {
  const double diag = std::max(boundingDiagonal(quads.V), 1e-300);
  double sum = 0, worst = 0;
  for (int i = 0; i < ns; ++i) {
    const double r = residual.row(i).norm();
    sum += r * r;
    worst = std::max(worst, r);
  }
  fit.l2 = ns > 0 ? std::sqrt(sum / ns) / diag : 0;
  fit.linf = worst / diag;
}

// ---- preview: uniform refinement, vertices on the limit surface ----
void Fitter::buildPreview() {
  std::unique_ptr<Far::TopologyRefiner> uniform = cm.refiner();
  Far::TopologyRefiner::UniformOptions uniformOptions(options.previewLevel);
  uniformOptions.fullTopologyInLastLevel = true;
  uniform->RefineUniform(uniformOptions);
  const int total = uniform->GetNumVerticesTotal();
  std::vector<Point3> verts(total);
  for (int v = 0; v < nc; ++v)
    for (int k = 0; k < 3; ++k) verts[v].p[k] = fit.controlPoints(v, k);
  Far::PrimvarRefinerReal<double> primvar(*uniform);
  Point3* src = verts.data();
  for (int level = 1; level <= options.previewLevel; ++level) {
    Point3* dst = src + uniform->GetLevel(level - 1).GetNumVertices();
    primvar.Interpolate(level, src, dst);
    src = dst;
  }
  const Far::TopologyLevel& last = uniform->GetLevel(options.previewLevel);
  std::vector<Point3> limit(last.GetNumVertices());
  primvar.Limit(src, limit);
  fit.previewV.resize(last.GetNumVertices(), 3);
  for (int v = 0; v < last.GetNumVertices(); ++v)
    for (int k = 0; k < 3; ++k) fit.previewV(v, k) = limit[v].p[k];
  fit.previewQ.resize(last.GetNumFaces(), 4);
  fit.previewPatch.assign(last.GetNumFaces(), -1);
  for (int f = 0; f < last.GetNumFaces(); ++f) {
    const auto fv = last.GetFaceVertices(f);
    TMESH_CHECK(fv.size() == 4, "surface fit: a refined face is not a quad");
    for (int k = 0; k < 4; ++k) fit.previewQ(f, k) = fv[k];
    int parent = f;
    for (int level = options.previewLevel; level >= 1; --level)
      parent = uniform->GetLevel(level).GetFaceParentFace(parent);
    fit.previewPatch[f] = fit.controlFacePatch[parent];
  }
}

} // namespace

SurfaceFit fitSurface(const QuadMesh& quads, const TMesh& tm, const FitOptions& options,
                      const ProgressCallback& progress) {
  checkFitInputs(quads, tm, options);
  const auto t0 = std::chrono::steady_clock::now();
  reportProgress(progress, "fit", 0.0);
  Fitter s(quads, tm, options, progress);
  s.splitRepeatedEdges();
  s.buildControlPolygons();
  s.addFeatureCreases();
  s.buildCells();
  s.placeSamples();
  reportProgress(progress, "fit", 0.2);
  s.buildPatchTable();
  s.LtL = s.regularization();
  s.fitWithParameterCorrections();
  s.measureResidual();
  reportProgress(progress, "fit", 0.8);
  if (options.previewLevel > 0) s.buildPreview();
  SurfaceFit fit = std::move(s.fit);
  fit.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  reportProgress(progress, "fit", 1.0);
  return fit;
}

} // namespace tmesh
