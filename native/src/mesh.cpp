#include "tmesh/mesh.h"

#include "detail/mesh_repair.h"
#include "detail/sparse_cholesky.h"
#include "detail/union_find.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdlib>
#include <numeric>
#include <sstream>
#include <tuple>
#include <unordered_map>

namespace tmesh {
namespace {

using Vec3 = Eigen::Vector3d;

std::string vecString(const Vec3& p) {
  std::ostringstream os;
  os << "(" << p.x() << ", " << p.y() << ", " << p.z() << ")";
  return os.str();
}

uint64_t edgeKey(int a, int b) {
  if (a > b) std::swap(a, b);
  return (uint64_t(uint32_t(a)) << 32) | uint32_t(b);
}

double triangleArea(const RowMatrixXd& V, int a, int b, int c) {
  Vec3 pa = V.row(a), pb = V.row(b), pc = V.row(c);
  return 0.5 * (pb - pa).cross(pc - pa).norm();
}

struct Vec3Hash {
  size_t operator()(const std::array<double, 3>& p) const {
    size_t h = 0;
    for (double x : p) {
      if (x == 0) x = 0; // -0 == +0
      h ^= std::hash<double>()(x) + 0x9e3779b97f4a7c15ULL + (h << 6) + (h >> 2);
    }
    return h;
  }
};

double meanEdgeLengthOf(const RowMatrixXd& V, const RowMatrixXi& F) {
  double sum = 0;
  for (int f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) sum += (V.row(F(f, k)) - V.row(F(f, (k + 1) % 3))).norm();
  return F.rows() ? sum / (3.0 * F.rows()) : 0.0;
}

/// The repair steps, each either applied (with a warning) or turned into an error.
class Repairer {
public:
  Repairer(const MeshOptions& o, std::vector<std::string>& w) : options(o), warnings(w) {}

  void problem(bool found, const std::string& what, const std::string& fixed) {
    if (!found) return;
    if (options.repair == RepairPolicy::Reject) throw InvalidInput(what);
    warnings.push_back(fixed);
  }

private:
  const MeshOptions& options;
  std::vector<std::string>& warnings;
};

/// Flips the longest edge of each degenerate triangle where the flip is topologically valid and improves the
/// smaller of the two triangles' areas. Returns the number of degenerate triangles left.
int repairDegenerateByFlips(TriMesh& om, double areaTol, int maxRounds = 8) {
  auto area = [&](TriMesh::FaceHandle f) {
    auto it = om.cfv_iter(f);
    Vec3 a(om.point(*it).data()), b(om.point(*++it).data()), c(om.point(*++it).data());
    return 0.5 * (b - a).cross(c - a).norm();
  };
  int left = 0;
  for (int round = 0; round < maxRounds; ++round) {
    left = 0;
    bool changed = false;
    for (auto f : om.faces()) {
      if (area(f) >= areaTol) continue;
      TriMesh::HalfedgeHandle longest;
      double best = -1;
      for (auto h : om.fh_range(f)) {
        double len = om.calc_edge_length(h);
        if (len > best) best = len, longest = h;
      }
      auto e = om.edge_handle(longest);
      if (om.is_boundary(e) || !om.is_flip_ok(e)) {
        ++left;
        continue;
      }
      auto other = om.face_handle(om.opposite_halfedge_handle(longest));
      double before = std::min(area(f), area(other));
      om.flip(e);
      auto f0 = om.face_handle(longest), f1 = om.face_handle(om.opposite_halfedge_handle(longest));
      if (std::min(area(f0), area(f1)) <= before) {
        om.flip(e); // no improvement: undo
        ++left;
      } else {
        changed = true;
      }
    }
    if (!changed || left == 0) break;
  }
  return left;
}

void computeStats(Mesh& mesh, const MeshOptions& options) {
  auto& om = mesh.om;
  MeshStats& s = mesh.stats;
  s.vertices = int(om.n_vertices());
  s.triangles = int(om.n_faces());
  s.edges = int(om.n_edges());
  s.boundaryEdges = 0;
  for (auto e : om.edges())
    if (om.is_boundary(e)) ++s.boundaryEdges;
  // boundary loops
  std::vector<char> seen(om.n_halfedges(), 0);
  s.boundaryLoops = 0;
  for (auto h : om.halfedges()) {
    if (!om.is_boundary(h) || seen[h.idx()]) continue;
    ++s.boundaryLoops;
    auto c = h;
    do {
      seen[c.idx()] = 1;
      c = om.next_halfedge_handle(c);
    } while (c != h && !seen[c.idx()]);
  }
  // components (faces connected through edges; bowties are rejected, so vertex- and edge-connectivity agree)
  detail::UnionFind uf(om.n_faces());
  for (auto e : om.edges()) {
    if (om.is_boundary(e)) continue;
    uf.unite(om.face_handle(om.halfedge_handle(e, 0)).idx(), om.face_handle(om.halfedge_handle(e, 1)).idx());
  }
  s.components = uf.countSets();
  s.eulerCharacteristic = s.vertices - s.edges + s.triangles;
  s.genus = (2 * s.components - s.eulerCharacteristic - s.boundaryLoops) / 2;
  const double sharp = options.sharpAngleDegrees * M_PI / 180.0;
  s.sharpEdges = 0;
  for (int e = 0; e < s.edges; ++e)
    if (dihedralAngle(mesh, e) > sharp) ++s.sharpEdges;
  s.diagonal = boundingDiagonal(mesh.V);
  s.meanEdgeLength = 0;
  for (auto e : om.edges()) s.meanEdgeLength += om.calc_edge_length(e);
  s.meanEdgeLength /= std::max<size_t>(1, om.n_edges());
  s.area = 0;
  for (int f = 0; f < mesh.numFaces(); ++f) s.area += triangleArea(mesh.V, mesh.F(f, 0), mesh.F(f, 1), mesh.F(f, 2));
}

/// Spreads the low 21 bits of x to every third bit (bit i -> bit 3 i).
uint64_t spreadBits3(uint64_t x) {
  x &= 0x1fffff;
  x = (x | x << 32) & 0x1f00000000ffffULL;
  x = (x | x << 16) & 0x1f0000ff0000ffULL;
  x = (x | x << 8) & 0x100f00f00f00f00fULL;
  x = (x | x << 4) & 0x10c30c30c30c30c3ULL;
  x = (x | x << 2) & 0x1249249249249249ULL;
  return x;
}

/// Re-indexes the mesh into an order of its geometry alone, so that the same surface gives the same arrays (and the
/// same layout) whatever the order of the caller's triangles and vertices, and elements close on the surface are
/// close in memory: triangles along a Morton (Z-order) curve through their centroids (equal codes by the centroid,
/// then by the corners' positions), each triangle's corners rotated to start at its lowest corner (x, then y, then
/// z; the orientation is kept), vertices in the order the triangles first use them. The origin maps follow.
void reorderCanonically(RowMatrixXd& V, RowMatrixXi& F, std::vector<int>& vertexOrigin,
                        std::vector<int>& faceOrigin) {
  const int nf = int(F.rows()), nv = int(V.rows());
  const Eigen::RowVector3d lo = V.colwise().minCoeff(), hi = V.colwise().maxCoeff();
  const double extent = std::max((hi - lo).maxCoeff(), std::numeric_limits<double>::min());
  const double cells = double((1 << 21) - 1) / extent;
  using Point = std::array<double, 3>;
  const auto point = [&](int v) { return Point{V(v, 0), V(v, 1), V(v, 2)}; };
  // Rotation of each triangle: corner 0 at its lowest position.
  std::vector<int> first(nf, 0);
  for (int f = 0; f < nf; ++f)
    for (int k = 1; k < 3; ++k)
      if (point(F(f, k)) < point(F(f, first[f]))) first[f] = k;
  struct Key {
    uint64_t code;
    Point centroid;
    std::array<Point, 3> corners;
    int face;
    bool operator<(const Key& o) const {
      return std::tie(code, centroid, corners, face) < std::tie(o.code, o.centroid, o.corners, o.face);
    }
  };
  std::vector<Key> key(nf);
  for (int f = 0; f < nf; ++f) {
    const Eigen::RowVector3d c = (V.row(F(f, 0)) + V.row(F(f, 1)) + V.row(F(f, 2))) / 3.0;
    uint64_t code = 0;
    for (int d = 0; d < 3; ++d)
      code |= spreadBits3(uint64_t(std::clamp((c[d] - lo[d]) * cells, 0.0, 2097151.0))) << d;
    key[f] = {code, {c[0], c[1], c[2]}, {}, f};
    for (int k = 0; k < 3; ++k) key[f].corners[k] = point(F(f, (first[f] + k) % 3));
  }
  std::sort(key.begin(), key.end());
  std::vector<int> newVertex(nv, -1), vertexOrder;
  vertexOrder.reserve(nv);
  RowMatrixXi Fo(nf, 3);
  std::vector<int> fo(nf);
  for (int i = 0; i < nf; ++i) {
    const int f = key[i].face;
    fo[i] = faceOrigin[f];
    for (int k = 0; k < 3; ++k) {
      const int old = F(f, (first[f] + k) % 3);
      int& v = newVertex[old];
      if (v < 0) v = int(vertexOrder.size()), vertexOrder.push_back(old);
      Fo(i, k) = v;
    }
  }
  RowMatrixXd Vo(nv, 3);
  std::vector<int> vo(nv);
  for (int i = 0; i < nv; ++i) Vo.row(i) = V.row(vertexOrder[i]), vo[i] = vertexOrigin[vertexOrder[i]];
  V = std::move(Vo);
  F = std::move(Fo);
  vertexOrigin = std::move(vo);
  faceOrigin = std::move(fo);
}

/// Removes the vertices no triangle uses (in the statistics an isolated vertex would count in chi and the genus),
/// keeping the others' order.
void dropUnusedVertices(RowMatrixXd& V, RowMatrixXi& F, std::vector<int>& vertexOrigin) {
  std::vector<int> newIndex(V.rows(), 0);
  for (int i = 0; i < F.size(); ++i) newIndex[F.data()[i]] = 1;
  int n = 0;
  for (int& k : newIndex) k = k ? n++ : -1;
  if (n == V.rows()) return;
  RowMatrixXd W(n, 3);
  std::vector<int> origin(n);
  for (int v = 0; v < V.rows(); ++v)
    if (newIndex[v] >= 0) W.row(newIndex[v]) = V.row(v), origin[newIndex[v]] = vertexOrigin[v];
  for (int i = 0; i < F.size(); ++i) F.data()[i] = newIndex[F.data()[i]];
  V = std::move(W);
  vertexOrigin = std::move(origin);
}

/// Non-manifold edges split into sheets, orientation made consistent, bowtie vertices split (detail::repairTopology),
/// each change a warning that names the first element in the caller's ids.
void repairTopologyOf(const RowMatrixXi& Fin, const std::vector<int>& keptFaces, RowMatrixXd& V, RowMatrixXi& F,
                      Mesh& mesh) {
  std::vector<int> cornerSource(size_t(3) * F.rows());
  for (int i = 0; i < F.rows(); ++i)
    for (int k = 0; k < 3; ++k) cornerSource[size_t(3 * i + k)] = Fin(keptFaces[i], k);
  const std::vector<int> namesBefore = mesh.vertexOrigin;
  const auto report = detail::repairTopology(V, F, mesh.vertexOrigin, cornerSource, mesh.faceOrigin);
  if (report.nonManifoldEdges > 0)
    mesh.warnings.push_back("split " + std::to_string(report.nonManifoldEdges) +
                            " non-manifold edges (shared by more than two triangles) into manifold sheets (first: "
                            "between vertices " + std::to_string(namesBefore[report.exampleEdgeA]) + " and " +
                            std::to_string(namesBefore[report.exampleEdgeB]) + ")");
  if (report.reorientedTriangles > 0)
    mesh.warnings.push_back("re-oriented " + std::to_string(report.reorientedTriangles) +
                            " triangles to agree with their neighbours (flipped normals; first: triangle " +
                            std::to_string(mesh.faceOrigin[report.exampleReoriented]) + ")");
  if (report.splitVertices > 0 || report.addedVertices > 0)
    mesh.warnings.push_back("split " + std::to_string(report.splitVertices) +
                            " non-manifold vertices (bowties, whose triangles form several fans) into separate "
                            "copies (" + std::to_string(report.addedVertices) + " vertices added; first: vertex " +
                            std::to_string(mesh.vertexOrigin[std::max(report.exampleSplit, 0)]) + ")");
}

/// The mesh again without the zero-area triangles that no edge flip repaired (collinear corners with no flippable
/// neighbour): they carry no surface, and dropping them leaves a slit of zero width. `mesh` holds the origins and
/// warnings so far; (V, F) are its arrays after the flips.
Mesh withoutDegenerateTriangles(const Mesh& mesh, const RowMatrixXd& V, const RowMatrixXi& F, double tol,
                                const MeshOptions& options, const std::string& what) {
  std::vector<int> kept;
  int firstDropped = -1;
  for (int f = 0; f < F.rows(); ++f) {
    if (triangleArea(V, F(f, 0), F(f, 1), F(f, 2)) > tol) kept.push_back(f);
    else if (firstDropped < 0) firstDropped = f;
  }
  TMESH_REQUIRE(!kept.empty(), what << "; every triangle has zero area");
  RowMatrixXi K(Eigen::Index(kept.size()), 3);
  for (size_t i = 0; i < kept.size(); ++i) K.row(Eigen::Index(i)) = F.row(kept[i]);
  Mesh inner = buildMesh(V, K, options);
  for (int& v : inner.vertexOrigin) v = mesh.vertexOrigin[v];
  for (int& f : inner.faceOrigin) f = mesh.faceOrigin[kept[f]];
  std::vector<std::string> warnings = mesh.warnings;
  warnings.push_back(what + ": dropped the " + std::to_string(F.rows() - Eigen::Index(kept.size())) +
                     " that no edge flip could repair (first: triangle " + std::to_string(mesh.faceOrigin[firstDropped]) +
                     "; zero area, so no surface is lost)");
  inner.warnings = std::move(warnings);
  return inner;
}

/// The checks of the caller's arrays that no repair can fix: the options, the shapes, finite coordinates within the
/// range every stage handles, and vertex indices in range.
void validateArrays(const RowMatrixXd& Vin, const RowMatrixXi& Fin, const MeshOptions& options) {
  validate(options);
  TMESH_REQUIRE(Vin.rows() > 0, "the mesh is empty: it has no vertices");
  TMESH_REQUIRE(Vin.cols() == 3, "vertices must be a #V by 3 array, got " << Vin.rows() << " by " << Vin.cols());
  TMESH_REQUIRE(Fin.rows() > 0, "the mesh has no triangles (" << Vin.rows() << " vertices, 0 faces)");
  TMESH_REQUIRE(Fin.cols() == 3, "faces must be triangles (a #F by 3 array), got " << Fin.rows() << " by "
                                                                                     << Fin.cols());
  const int nv = int(Vin.rows());
  for (int i = 0; i < nv; ++i)
    TMESH_REQUIRE(Vin.row(i).allFinite(), "vertex " << i << " has a non-finite coordinate "
                                                    << vecString(Vin.row(i).transpose()));
  // Geometry code squares lengths up to four times (products of cross products): beyond |x| ~ 1e38 that overflows
  // and below ~1e-38 it underflows, silently changing results. Within these bounds every stage is scale invariant.
  {
    const double maxAbs = Vin.cwiseAbs().maxCoeff();
    const double diag = boundingDiagonal(Vin);
    TMESH_REQUIRE(maxAbs <= 1e36, "coordinates are too large (largest magnitude " << maxAbs
                                                                                  << " > 1e36): rescale the mesh");
    TMESH_REQUIRE(diag >= 1e-30 || diag == 0, "the mesh is too small (bounding-box diagonal " << diag
                                                                                           << " < 1e-30): rescale it");
  }
  for (int f = 0; f < Fin.rows(); ++f)
    for (int k = 0; k < 3; ++k)
      TMESH_REQUIRE(Fin(f, k) >= 0 && Fin(f, k) < nv, "triangle " << f << " references vertex " << Fin(f, k)
                                                                  << ", but the mesh has " << nv
                                                                  << " vertices (valid indices 0.." << nv - 1 << ")");
}

/// Step 1 of buildMesh: the vertex each vertex is merged into (the first at its position; itself when
/// MeshOptions::mergeDuplicateVertices is off).
std::vector<int> duplicateRepresentatives(const RowMatrixXd& Vin, const MeshOptions& options, Repairer& repair) {
  const int nv = int(Vin.rows());
  std::vector<int> rep(nv);
  std::unordered_map<std::array<double, 3>, int, Vec3Hash> first;
  first.reserve(nv);
  int count = 0, exampleA = -1, exampleB = -1;
  for (int i = 0; i < nv; ++i) {
    if (!options.mergeDuplicateVertices) {
      rep[i] = i;
      continue;
    }
    std::array<double, 3> p{Vin(i, 0) + 0.0, Vin(i, 1) + 0.0, Vin(i, 2) + 0.0};
    auto [it, inserted] = first.emplace(p, i);
    rep[i] = it->second;
    if (!inserted) {
      if (count++ == 0) exampleA = it->second, exampleB = i;
    }
  }
  std::ostringstream what, fixed;
  what << "vertices " << exampleA << " and " << exampleB << " are duplicates (same position) and " << count - 1
       << " more";
  fixed << "merged " << count << " duplicate vertices (first: " << exampleB << " into " << exampleA << ")";
  repair.problem(count > 0, what.str(), fixed.str());
  return rep;
}

/// Step 2 of buildMesh: the caller's triangles that are kept (in their order), after `rep` merged the vertices.
std::vector<int> keptTriangles(const RowMatrixXi& Fin, const std::vector<int>& rep, Repairer& repair) {
  const int nv = int(rep.size());
  std::vector<int> keptFaces;
  keptFaces.reserve(Fin.rows());
  // Triangles with distinct corners, keyed by their sorted corners; grouped by the smallest (a counting sort),
  // each group sorted by (key, triangle): a duplicate is an entry whose key equals the one before it, and the
  // first triangle of a key is the one it duplicates. Linear in the triangles up to the groups' small sorts.
  struct Keyed {
    std::array<int, 3> key;
    int face;
  };
  std::vector<int> start(size_t(nv) + 1, 0);
  std::vector<char> valid(size_t(Fin.rows()), 0);
  int repeated = 0, duplicates = 0, exRepeated = -1, exDup = -1, exDupOf = -1;
  for (int f = 0; f < Fin.rows(); ++f) {
    const int a = rep[Fin(f, 0)], b = rep[Fin(f, 1)], c = rep[Fin(f, 2)];
    if (a == b || b == c || a == c) {
      if (repeated++ == 0) exRepeated = f;
      continue;
    }
    valid[f] = 1;
    ++start[size_t(std::min({a, b, c})) + 1];
  }
  for (int v = 0; v < nv; ++v) start[v + 1] += start[v];
  std::vector<Keyed> keyed(static_cast<size_t>(start[nv]));
  {
    std::vector<int> next(start.begin(), start.end() - 1);
    for (int f = 0; f < Fin.rows(); ++f) {
      if (!valid[f]) continue;
      std::array<int, 3> key{rep[Fin(f, 0)], rep[Fin(f, 1)], rep[Fin(f, 2)]};
      std::sort(key.begin(), key.end());
      keyed[size_t(next[key[0]]++)] = {key, f};
    }
  }
  std::vector<int> duplicateOf(size_t(Fin.rows()), -1);
  for (int v = 0; v < nv; ++v) {
    auto b = keyed.begin() + start[v], e = keyed.begin() + start[v + 1];
    if (e - b < 2) continue;
    std::sort(b, e, [](const Keyed& x, const Keyed& y) { return std::tie(x.key, x.face) < std::tie(y.key, y.face); });
    for (auto it = b + 1; it != e; ++it)
      if (it->key == (it - 1)->key)
        duplicateOf[it->face] = duplicateOf[(it - 1)->face] >= 0 ? duplicateOf[(it - 1)->face] : (it - 1)->face;
  }
  for (int f = 0; f < Fin.rows(); ++f) {
    if (!valid[f]) continue;
    if (duplicateOf[f] >= 0) {
      if (duplicates++ == 0) exDup = f, exDupOf = duplicateOf[f];
      continue;
    }
    keptFaces.push_back(f);
  }
  std::ostringstream w1, f1, w2, f2;
  w1 << "triangle " << exRepeated << " is degenerate: two of its corners are the same vertex";
  f1 << "dropped " << repeated << " triangles with a repeated corner (first: triangle " << exRepeated << ")";
  repair.problem(repeated > 0, w1.str() + (repeated > 1 ? " (and " + std::to_string(repeated - 1) + " more)" : ""),
                 f1.str());
  w2 << "triangle " << exDup << " duplicates triangle " << exDupOf;
  f2 << "dropped " << duplicates << " duplicate triangles (first: triangle " << exDup << ", same as " << exDupOf
     << ")";
  repair.problem(duplicates > 0, w2.str(), f2.str());
  return keptFaces;
}

/// Step 3 of buildMesh: the new index of each caller vertex that the kept triangles use (-1 for the others), whose
/// caller ids go to mesh.vertexOrigin in order.
std::vector<int> compactVertices(const RowMatrixXi& Fin, const std::vector<int>& keptFaces, const std::vector<int>& rep,
                                 Mesh& mesh, Repairer& repair) {
  const int nv = int(rep.size());
  std::vector<int> newIndex(nv, -1);
  int unreferenced = 0, exUnref = -1;
  std::vector<char> used(nv, 0);
  for (int f : keptFaces)
    for (int k = 0; k < 3; ++k) used[rep[Fin(f, k)]] = 1;
  for (int i = 0; i < nv; ++i) {
    if (used[i]) {
      newIndex[i] = int(mesh.vertexOrigin.size());
      mesh.vertexOrigin.push_back(i);
    } else if (rep[i] == i) {
      if (unreferenced++ == 0) exUnref = i;
    }
  }
  std::ostringstream what, fixed;
  what << "vertex " << exUnref << " is not referenced by any triangle"
       << (unreferenced > 1 ? " (and " + std::to_string(unreferenced - 1) + " more)" : "");
  fixed << "removed " << unreferenced << " unreferenced vertices (first: " << exUnref << ")";
  repair.problem(unreferenced > 0, what.str(), fixed.str());
  return newIndex;
}

/// The half-edges of F grouped by their first vertex (a counting sort), each group sorted by (second vertex,
/// triangle).
struct HalfEdgeGroups {
  struct HalfEdge {
    int to, face;
  };
  std::vector<int> start; ///< #V + 1: vertex v's group is out[start[v] .. start[v + 1])
  std::vector<HalfEdge> out;

  HalfEdgeGroups(const RowMatrixXi& F, int nvOut) : start(size_t(nvOut) + 1, 0) {
    const int nf = int(F.rows());
    for (int f = 0; f < nf; ++f)
      for (int k = 0; k < 3; ++k) ++start[size_t(F(f, k)) + 1];
    for (int v = 0; v < nvOut; ++v) start[v + 1] += start[v];
    out.resize(static_cast<size_t>(start[nvOut]));
    {
      std::vector<int> next(start.begin(), start.end() - 1);
      for (int f = 0; f < nf; ++f)
        for (int k = 0; k < 3; ++k) out[size_t(next[F(f, k)]++)] = {F(f, (k + 1) % 3), f};
    }
    const auto byTarget = [](const HalfEdge& x, const HalfEdge& y) {
      return std::tie(x.to, x.face) < std::tie(y.to, y.face);
    };
    for (int v = 0; v < nvOut; ++v) std::sort(out.begin() + start[v], out.begin() + start[v + 1], byTarget);
  }

  // The half-edges from a to b: a range of a's group, ordered by triangle.
  std::pair<std::vector<HalfEdge>::const_iterator, std::vector<HalfEdge>::const_iterator> halfEdges(int a,
                                                                                                    int b) const {
    return std::equal_range(out.begin() + start[a], out.begin() + start[a + 1], HalfEdge{b, 0},
                            [](const HalfEdge& x, const HalfEdge& y) { return x.to < y.to; });
  }
};

/// Step 4 of buildMesh: throws InvalidInput on the first non-manifold edge or inconsistently oriented triangle.
void checkManifoldEdges(const RowMatrixXi& F, const HalfEdgeGroups& groups, const Mesh& mesh) {
  const int nf = int(F.rows());
  for (int f = 0; f < nf; ++f) {
    for (int k = 0; k < 3; ++k) {
      int a = F(f, k), b = F(f, (k + 1) % 3);
      const auto ab = groups.halfEdges(a, b), ba = groups.halfEdges(b, a);
      if ((ab.second - ab.first) + (ba.second - ba.first) > 2) {
        std::vector<int> faces;
        for (int g = 0; g < F.rows(); ++g)
          for (int j = 0; j < 3; ++j)
            if (edgeKey(F(g, j), F(g, (j + 1) % 3)) == edgeKey(a, b)) faces.push_back(g);
        // Named in the caller's ids, lowest first (the same message whatever the order the mesh came in).
        for (int& g : faces) g = mesh.faceOrigin[g];
        std::sort(faces.begin(), faces.end());
        const int oa = mesh.vertexOrigin[a], ob = mesh.vertexOrigin[b];
        std::ostringstream os;
        os << "non-manifold edge between vertices " << std::min(oa, ob) << " and " << std::max(oa, ob)
           << ": shared by " << faces.size() << " triangles (";
        for (size_t i = 0; i < faces.size(); ++i) os << (i ? ", " : "") << faces[i];
        os << ")";
        throw InvalidInput(os.str());
      }
      const int firstFace = ab.first->face; // the first triangle that traverses a -> b
      if (firstFace != f)
        throw InvalidInput("inconsistent orientation: triangles " + std::to_string(mesh.faceOrigin[firstFace]) +
                           " and " + std::to_string(mesh.faceOrigin[f]) + " both traverse the edge from vertex " +
                           std::to_string(mesh.vertexOrigin[a]) + " to vertex " +
                           std::to_string(mesh.vertexOrigin[b]) +
                           " in the same direction (flipped normals, or a non-orientable surface)");
    }
  }
}

/// Step 5 of buildMesh: throws InvalidInput on the first vertex whose triangles form more than one fan.
void checkSingleFans(const RowMatrixXi& F, int nvOut, const HalfEdgeGroups& groups, const Mesh& mesh) {
  const int nf = int(F.rows());
  detail::UnionFind corners(3 * F.rows());
  for (int f = 0; f < nf; ++f) {
    for (int k = 0; k < 3; ++k) {
      int a = F(f, k), b = F(f, (k + 1) % 3);
      const auto ba = groups.halfEdges(b, a);
      if (ba.first == ba.second) continue;
      int g = ba.first->face;
      int ga = 0, gb = 0;
      for (int j = 0; j < 3; ++j) {
        if (F(g, j) == a) ga = j;
        if (F(g, j) == b) gb = j;
      }
      corners.unite(3 * f + k, 3 * g + ga);
      corners.unite(3 * f + (k + 1) % 3, 3 * g + gb);
    }
  }
  std::vector<int> fanRoot(nvOut, -1);
  for (int f = 0; f < F.rows(); ++f) {
    for (int k = 0; k < 3; ++k) {
      int v = F(f, k), r = corners.find(3 * f + k);
      if (fanRoot[v] < 0) fanRoot[v] = r;
      else if (fanRoot[v] != r)
        throw InvalidInput("non-manifold vertex " + std::to_string(mesh.vertexOrigin[v]) +
                           ": its triangles form more than one fan (a bowtie), e.g. at triangle " +
                           std::to_string(mesh.faceOrigin[f]));
    }
  }
}

/// Step 6 of buildMesh: mesh.om from (V, F), face f of OpenMesh being row f of F.
void addHalfEdges(Mesh& mesh, const RowMatrixXd& V, const RowMatrixXi& F) {
  const int nvOut = int(V.rows());
  auto& om = mesh.om;
  om.reserve(nvOut, F.rows() * 3 / 2 + 3, F.rows());
  for (int i = 0; i < nvOut; ++i) om.add_vertex(TriMesh::Point(V(i, 0), V(i, 1), V(i, 2)));
  for (int f = 0; f < F.rows(); ++f) {
    auto fh = om.add_face(om.vertex_handle(F(f, 0)), om.vertex_handle(F(f, 1)), om.vertex_handle(F(f, 2)));
    if (!fh.is_valid())
      throw InvalidInput("triangle " + std::to_string(mesh.faceOrigin[f]) +
                         " cannot be added to a manifold mesh (complex edge or vertex)");
    TMESH_CHECK(fh.idx() == f, "OpenMesh face index mismatch");
  }
}

/// Step 7 of buildMesh: flips edges of the triangles of area <= tol (F follows the flips), or throws InvalidInput on
/// them under RepairPolicy::Reject. Returns true if some are left: `what` then names them, and the caller drops them
/// (withoutDegenerateTriangles); else a repair adds its warning.
bool flipZeroAreaTriangles(Mesh& mesh, const RowMatrixXd& V, RowMatrixXi& F, double tol, const MeshOptions& options,
                           std::string& what) {
  auto& om = mesh.om;
  int degenerate = 0, exDeg = -1;
  for (int f = 0; f < F.rows(); ++f)
    if (triangleArea(V, F(f, 0), F(f, 1), F(f, 2)) <= tol) {
      if (degenerate++ == 0) exDeg = mesh.faceOrigin[f];
    }
  if (degenerate == 0) return false;
  std::ostringstream os;
  os << "triangle " << exDeg << " has zero area"
     << (degenerate > 1 ? " (and " + std::to_string(degenerate - 1) + " more)" : "");
  what = os.str();
  if (options.repair == RepairPolicy::Reject) throw InvalidInput(what);
  const int left = repairDegenerateByFlips(om, tol);
  for (auto f : om.faces()) {
    int k = 0;
    for (auto v : om.fv_range(f)) F(f.idx(), k++) = v.idx();
  }
  if (left > 0) return true;
  mesh.warnings.push_back("repaired " + std::to_string(degenerate) +
                          " zero-area triangles by edge flips (first: triangle " + std::to_string(exDeg) +
                          "); flipped triangles keep their original triangle ids");
  return false;
}

} // namespace

Mesh buildMesh(const RowMatrixXd& Vin, const RowMatrixXi& Fin, const MeshOptions& options) {
  validateArrays(Vin, Fin, options);
  Mesh mesh;
  Repairer repair(options, mesh.warnings);

  // 1. Duplicate vertices (exactly equal positions) are merged into the first.
  const std::vector<int> rep = duplicateRepresentatives(Vin, options, repair);

  // 2. Triangles with a repeated corner and duplicate triangles (same vertex set) are dropped.
  const std::vector<int> keptFaces = keptTriangles(Fin, rep, repair);
  TMESH_REQUIRE(!keptFaces.empty(), "the mesh has no valid triangles (all " << Fin.rows() << " are degenerate)");

  // 3. Unreferenced vertices are removed; vertices are re-indexed compactly.
  const std::vector<int> newIndex = compactVertices(Fin, keptFaces, rep, mesh, repair);
  RowMatrixXd V(Eigen::Index(mesh.vertexOrigin.size()), 3);
  for (int i = 0; i < V.rows(); ++i) V.row(i) = Vin.row(mesh.vertexOrigin[i]);
  RowMatrixXi F(int(keptFaces.size()), 3);
  for (int i = 0; i < F.rows(); ++i)
    for (int k = 0; k < 3; ++k) F(i, k) = newIndex[rep[Fin(keptFaces[i], k)]];
  mesh.faceOrigin = keptFaces;
  if (options.repair == RepairPolicy::Repair) {
    repairTopologyOf(Fin, keptFaces, V, F, mesh); // may add vertices
    dropUnusedVertices(V, F, mesh.vertexOrigin);   // and leave some unused (office_chair: 16)
  }
  const int nvOut = int(V.rows());
  if (options.reorderMinTriangles >= 0 && F.rows() >= options.reorderMinTriangles)
    reorderCanonically(V, F, mesh.vertexOrigin, mesh.faceOrigin);

  // 4. Manifold edges and consistent orientation, with the first offending element named. Half-edges are grouped
  // by their first vertex (a counting sort), each group sorted by (second vertex, triangle): every lookup below is a
  // binary search in one vertex's few half-edges, linear in the mesh and cache-friendly (hash maps of the edges were
  // most of this stage's time from ~50k triangles on).
  {
    const HalfEdgeGroups groups(F, nvOut);
    checkManifoldEdges(F, groups, mesh);
    // 5. Non-manifold (bowtie) vertices: the triangles around a vertex must form a single fan.
    checkSingleFans(F, nvOut, groups, mesh);
  }

  // 6. Half-edge structure.
  addHalfEdges(mesh, V, F);

  // 7. Zero-area triangles with distinct corners: edge flips where they help.
  {
    const double mel = meanEdgeLengthOf(V, F);
    const double tol = options.degenerateAreaTolerance * mel * mel;
    std::string what;
    if (flipZeroAreaTriangles(mesh, V, F, tol, options, what))
      return withoutDegenerateTriangles(mesh, V, F, tol, options, what);
  }
  mesh.V = std::move(V);
  mesh.F = std::move(F);
  computeStats(mesh, options);
  // 8. One elimination order for the large per-vertex systems of the stages (two unknowns per vertex reach the
  // supernodal size at half its unknowns). The stages use it only on systems without feature curves, which change
  // the graph; a mesh with sharp edges will have them.
  if (2 * Eigen::Index(mesh.numVertices()) >= detail::kSupernodalFromUnknowns && mesh.stats.sharpEdges == 0)
    mesh.eliminationOrder = vertexEliminationOrder(mesh);
  return mesh;
}

Mesh meshFromValidArrays(const RowMatrixXd& V, const RowMatrixXi& F, std::vector<int> vertexOrigin,
                         std::vector<int> faceOrigin, const MeshOptions& options) {
  Mesh mesh;
  auto& om = mesh.om;
  om.reserve(V.rows(), F.rows() * 3 / 2 + 3, F.rows());
  for (int i = 0; i < V.rows(); ++i) om.add_vertex(TriMesh::Point(V(i, 0), V(i, 1), V(i, 2)));
  for (int f = 0; f < F.rows(); ++f) {
    auto fh = om.add_face(om.vertex_handle(F(f, 0)), om.vertex_handle(F(f, 1)), om.vertex_handle(F(f, 2)));
    TMESH_CHECK(fh.is_valid() && fh.idx() == f, "triangle " << f << " does not fit a manifold mesh");
  }
  mesh.V = V;
  mesh.F = F;
  mesh.vertexOrigin = std::move(vertexOrigin);
  mesh.faceOrigin = std::move(faceOrigin);
  computeStats(mesh, options);
  return mesh;
}

std::vector<int> vertexEliminationOrder(const Mesh& mesh) {
  const int nv = mesh.numVertices();
  // Lower-triangle pattern of the vertex graph: one entry per edge.
  Eigen::SparseMatrix<double> pattern(nv, nv);
  std::vector<Eigen::Triplet<double>> entries;
  entries.reserve(mesh.om.n_edges());
  for (const auto& eh : mesh.om.edges()) {
    const int a = eh.v0().idx(), b = eh.v1().idx();
    entries.emplace_back(std::max(a, b), std::min(a, b), 1.0);
  }
  pattern.setFromTriplets(entries.begin(), entries.end());
  return detail::nestedDissectionOrder(pattern);
}

double boundingDiagonal(const RowMatrixXd& V) {
  if (V.rows() == 0) return 0.0;
  return (V.colwise().maxCoeff() - V.colwise().minCoeff()).norm();
}

double dihedralAngle(const Mesh& mesh, int edge) {
  const auto& om = mesh.om;
  auto e = om.edge_handle(edge);
  if (om.is_boundary(e)) return 0.0;
  auto h0 = om.halfedge_handle(e, 0), h1 = om.halfedge_handle(e, 1);
  auto normal = [&](TriMesh::HalfedgeHandle h) {
    auto f = om.face_handle(h);
    int a = mesh.F(f.idx(), 0), b = mesh.F(f.idx(), 1), c = mesh.F(f.idx(), 2);
    Vec3 pa = mesh.V.row(a), pb = mesh.V.row(b), pc = mesh.V.row(c);
    return Vec3((pb - pa).cross(pc - pa));
  };
  Vec3 n0 = normal(h0), n1 = normal(h1);
  double l0 = n0.norm(), l1 = n1.norm();
  if (l0 == 0 || l1 == 0) return 0.0;
  n0 /= l0, n1 /= l1; // unit normals: the cross product of unnormalized ones overflows at large scales
  return std::atan2(n0.cross(n1).norm(), n0.dot(n1));
}

int cornerOf(const Mesh& mesh, int f, int v) {
  for (int k = 0; k < 3; ++k)
    if (mesh.F(f, k) == v) return k;
  TMESH_CHECK(false, "vertex " << v << " is not a corner of face " << f);
}

const char* remeshPolicyName(RemeshPolicy policy) {
  switch (policy) {
  case RemeshPolicy::Auto: return "auto";
  case RemeshPolicy::Always: return "always";
  case RemeshPolicy::Never: return "never";
  }
  return "auto";
}

RemeshPolicy parseRemeshPolicy(const std::string& name) {
  for (RemeshPolicy p : {RemeshPolicy::Auto, RemeshPolicy::Always, RemeshPolicy::Never})
    if (name == remeshPolicyName(p)) return p;
  throw InvalidInput("remesh must be 'auto', 'always' or 'never', got '" + name + "'");
}

} // namespace tmesh
