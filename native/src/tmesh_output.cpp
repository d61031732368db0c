// T-mesh read off a rectangle layout, its validation, triangle mapping, T-edge attached sets, and writers
// (Myles et al. 2010, Section 5.1).
#include "tmesh/tmesh.h"

#include <algorithm>
#include <fstream>
#include <map>
#include <numeric>
#include <sstream>
#include <unordered_map>

namespace tmesh {

namespace {

uint64_t edgeKey(const QuadMesh& qm, int q, int s) {
  const int n = qm.adjacentQuad(q, s);
  const int a = 4 * q + s;
  if (n < 0) return uint64_t(a);
  return uint64_t(std::min(a, 4 * n + qm.adjacentSide(q, s)));
}

// Patch-local corner offsets P[k], counter-clockwise.
const int kCornerS[4] = {0, 1, 1, 0};
const int kCornerT[4] = {0, 0, 1, 1};

} // namespace

const char* tVertexTypeName(TVertexType type) {
  switch (type) {
  case TVertexType::Regular:
    return "regular";
  case TVertexType::TJoint:
    return "tjoint";
  case TVertexType::Extraordinary:
    return "extraordinary";
  }
  return "regular";
}

TMesh tmeshFromLayout(PatchLayout& layout) {
  const QuadMesh& qm = layout.quads();
  const int nq = layout.numQuads();
  const int nv = int(qm.V.rows());
  TMesh tm;
  tm.quadPatch.assign(nq, QuadInPatch{});
  tm.quadVertexToTVertex.assign(nv, -1);

  // Vertices.
  for (int v = 0; v < nv; ++v) {
    if (!layout.isTVertex(v)) continue;
    TMeshVertex tv;
    tv.quadVertex = v;
    tv.position = qm.V.row(v).transpose();
    tv.onBoundary = layout.vertexOnBoundary(v);
    tv.valence = layout.tDegree(v);
    if (!tv.onBoundary && layout.vertexQuads(v).size() != 4)
      tv.type = TVertexType::Extraordinary;
    else if (layout.isTJoint(v))
      tv.type = TVertexType::TJoint;
    tm.quadVertexToTVertex[v] = int(tm.vertices.size());
    tm.vertices.push_back(tv);
  }

  // Patches.
  std::unordered_map<uint64_t, int> edgeOfKey;
  for (int f = 0; f < int(layout.faces().size()); ++f) {
    const LayoutFace& F0 = layout.faces()[f];
    if (!F0.alive || F0.size == 0) continue;
    TMESH_CHECK(F0.kind == FaceKind::Rect, "T-mesh: face " << f << " is not a rectangle");
    TMESH_CHECK(layout.validateFace(f), "T-mesh: face " << f << " is not a valid rectangle");
    const LayoutFace& F = layout.faces()[f];
    const int pid = int(tm.patches.size());
    TMeshPatch P;
    P.length = F.length;
    P.width = F.width;
    P.aspect = double(std::max(P.length, P.width)) / double(std::min(P.length, P.width));
    const int Ls = P.length, Wt = P.width;
    std::vector<std::array<int, 2>> grid(size_t(Ls) * Wt);
    std::array<int, 2> rowStart = F.origin;
    for (int t = 0; t < Wt; ++t) {
      if (t > 0) layout.step(rowStart, 1);
      std::array<int, 2> cur = rowStart;
      for (int s = 0; s < Ls; ++s) {
        if (s > 0) layout.step(cur, 0);
        grid[size_t(t) * Ls + s] = cur;
        P.quads.push_back(cur[0]);
        tm.quadPatch[cur[0]] = {pid, s, t, (cur[1] + 3) % 4};
      }
    }
    // Boundary walk: fine vertices and fine sides counter-clockwise from local (0, 0).
    std::vector<int> fv;
    std::vector<FineEdge> fe;
    auto at = [&](int s, int t) { return grid[size_t(t) * Ls + s]; };
    for (int s = 0; s < Ls; ++s) {
      auto g = at(s, 0);
      int r = (g[1] + 3) % 4;
      fv.push_back(qm.Q(g[0], r));
      fe.push_back({g[0], r});
    }
    for (int t = 0; t < Wt; ++t) {
      auto g = at(Ls - 1, t);
      int r = (g[1] + 3) % 4;
      fv.push_back(qm.Q(g[0], (r + 1) % 4));
      fe.push_back({g[0], (r + 1) % 4});
    }
    for (int s = Ls - 1; s >= 0; --s) {
      auto g = at(s, Wt - 1);
      int r = (g[1] + 3) % 4;
      fv.push_back(qm.Q(g[0], (r + 2) % 4));
      fe.push_back({g[0], (r + 2) % 4});
    }
    for (int t = Wt - 1; t >= 0; --t) {
      auto g = at(0, t);
      int r = (g[1] + 3) % 4;
      fv.push_back(qm.Q(g[0], (r + 3) % 4));
      fe.push_back({g[0], (r + 3) % 4});
    }
    const int cornerPos[4] = {0, Ls, Ls + Wt, 2 * Ls + Wt};
    for (int k = 0; k < 4; ++k) {
      const int tv = tm.quadVertexToTVertex[fv[cornerPos[k]]];
      TMESH_CHECK(tv >= 0, "T-mesh: corner " << k << " of patch " << pid << " is not a T-mesh vertex");
      P.corners[k] = tv;
    }
    const int n = int(fv.size());
    std::vector<int> loopPos; // positions of T-vertices along the boundary walk
    for (int i = 0; i < n; ++i)
      if (tm.quadVertexToTVertex[fv[i]] >= 0) loopPos.push_back(i);
    for (size_t i = 0; i < loopPos.size(); ++i) {
      const int i0 = loopPos[i], i1 = (i + 1 < loopPos.size()) ? loopPos[i + 1] : n;
      P.boundaryLoop.push_back(tm.quadVertexToTVertex[fv[i0]]);
      for (int k = 0; k < 4; ++k)
        if (cornerPos[k] == i0) P.cornerInLoop[k] = int(i);
      std::vector<FineEdge> chain(fe.begin() + i0, fe.begin() + i1);
      uint64_t key = UINT64_MAX;
      for (const auto& e : chain)
        key = std::min(key, edgeKey(qm, e.quad, e.side));
      int eid;
      auto it = edgeOfKey.find(key);
      if (it == edgeOfKey.end()) {
        eid = int(tm.edges.size());
        TMeshEdge E;
        E.v0 = tm.quadVertexToTVertex[fv[i0]];
        E.v1 = tm.quadVertexToTVertex[fv[i1 % n]];
        E.length = int(chain.size());
        E.patches[0] = pid;
        E.fineEdges = chain;
        tm.edges.push_back(E);
        edgeOfKey.emplace(key, eid);
      } else {
        eid = it->second;
        TMESH_CHECK(tm.edges[eid].patches[1] < 0 && tm.edges[eid].length == int(chain.size()),
                    "T-mesh: edge shared inconsistently between patches");
        tm.edges[eid].patches[1] = pid;
      }
      int side = 0;
      while (side < 3 && i0 >= cornerPos[side + 1])
        ++side;
      P.sides[side].push_back(eid);
    }
    tm.patches.push_back(std::move(P));
  }

  tm.stats.patches = int(tm.patches.size());
  tm.stats.vertices = int(tm.vertices.size());
  tm.stats.edges = int(tm.edges.size());
  for (const auto& v : tm.vertices) {
    if (v.type == TVertexType::TJoint) ++tm.stats.tJoints;
    if (v.type == TVertexType::Extraordinary) ++tm.stats.extraordinary;
  }
  return tm;
}

std::string validateTMesh(const QuadMesh& qm, const TMesh& tm) {
  std::ostringstream why;
  const int nq = int(qm.Q.rows());
  const int nv = int(qm.V.rows());
  if (int(tm.quadPatch.size()) != nq) return "quadPatch has the wrong size";
  std::vector<char> onBoundary(nv, 0);
  std::vector<int> valence(nv, 0);
  for (int q = 0; q < nq; ++q)
    for (int c = 0; c < 4; ++c) {
      ++valence[qm.Q(q, c)];
      if (qm.adjacentQuad(q, c) < 0) onBoundary[qm.Q(q, c)] = onBoundary[qm.Q(q, (c + 1) % 4)] = 1;
    }
  auto feature = [&](int q, int s) { return qm.sideIsFeature.size() && qm.sideIsFeature(q, s); };
  const int np = int(tm.patches.size());
  // Every quad in exactly one patch, cells tiling [0,L) x [0,W).
  std::vector<int> seen(nq, 0);
  for (int p = 0; p < np; ++p) {
    const auto& P = tm.patches[p];
    if (P.length <= 0 || P.width <= 0) return "patch " + std::to_string(p) + " is empty";
    if (int64_t(P.quads.size()) != int64_t(P.length) * P.width) {
      why << "patch " << p << ": " << P.quads.size() << " quads, L*W = " << P.length * P.width;
      return why.str();
    }
    std::vector<char> cell(size_t(P.length) * P.width, 0);
    for (int q : P.quads) {
      if (q < 0 || q >= nq) return "patch " + std::to_string(p) + " lists a quad out of range";
      if (seen[q]++) return "quad " + std::to_string(q) + " is in two patches";
      const auto& qp = tm.quadPatch[q];
      if (qp.patch != p) return "quad " + std::to_string(q) + " has the wrong patch id";
      if (qp.s < 0 || qp.s >= P.length || qp.t < 0 || qp.t >= P.width)
        return "quad " + std::to_string(q) + " lies outside its patch rectangle";
      if (cell[size_t(qp.t) * P.length + qp.s]++) return "two quads overlap in patch " + std::to_string(p);
    }
  }
  for (int q = 0; q < nq; ++q)
    if (!seen[q]) return "quad " + std::to_string(q) + " is in no patch";
  // Adjacency: neighbours inside the rectangle are the grid neighbours with consistent rotation; sides inside a
  // patch are not features; interior vertices are regular.
  const int dirS[4] = {0, 1, 0, -1}, dirT[4] = {-1, 0, 1, 0}; // local side 0 bottom, 1 right, 2 top, 3 left
  for (int q = 0; q < nq; ++q) {
    const auto& a = tm.quadPatch[q];
    const auto& P = tm.patches[a.patch];
    for (int k = 0; k < 4; ++k) {
      const int ld = ((k - a.rotation) % 4 + 4) % 4;
      const int s2 = a.s + dirS[ld], t2 = a.t + dirT[ld];
      const bool inside = s2 >= 0 && s2 < P.length && t2 >= 0 && t2 < P.width;
      const int n = qm.adjacentQuad(q, k);
      if (inside) {
        if (n < 0) return "quad " + std::to_string(q) + ": patch interior reaches the boundary";
        const auto& b = tm.quadPatch[n];
        const int ld2 = ((qm.adjacentSide(q, k) - b.rotation) % 4 + 4) % 4;
        if (b.patch != a.patch || b.s != s2 || b.t != t2 || ld2 != (ld + 2) % 4) {
          why << "patch " << a.patch << " is not a consistent grid at quad " << q;
          return why.str();
        }
        if (feature(q, k)) return "a feature side lies inside patch " + std::to_string(a.patch);
      } else if (n >= 0 && tm.quadPatch[n].patch == a.patch) {
        return "patch " + std::to_string(a.patch) + " touches itself across its boundary";
      }
    }
    if (a.s + 1 < P.length && a.t + 1 < P.width) {
      const int v = qm.Q(q, (a.rotation + 2) % 4);
      if (onBoundary[v] || valence[v] != 4) {
        why << "singular or boundary vertex " << v << " inside patch " << a.patch;
        return why.str();
      }
    }
  }
  // Corners, sides, boundary loops.
  const int nt = int(tm.vertices.size());
  for (int p = 0; p < np; ++p) {
    const auto& P = tm.patches[p];
    for (int k = 0; k < 4; ++k)
      if (P.corners[k] < 0 || P.corners[k] >= nt) return "patch " + std::to_string(p) + " has a bad corner";
    for (int i = 0; i < 4; ++i)
      for (int j = i + 1; j < 4; ++j)
        if (P.corners[i] == P.corners[j]) return "patch " + std::to_string(p) + " has two equal corners";
    for (int k = 0; k < 4; ++k) {
      if (P.cornerInLoop[k] < 0 || P.cornerInLoop[k] >= int(P.boundaryLoop.size()) ||
          P.boundaryLoop[P.cornerInLoop[k]] != P.corners[k])
        return "patch " + std::to_string(p) + ": corners and boundary loop disagree";
    }
    int sideLen[4] = {0, 0, 0, 0};
    for (int k = 0; k < 4; ++k) {
      if (P.sides[k].empty()) return "patch " + std::to_string(p) + " has an empty side";
      for (int e : P.sides[k])
        sideLen[k] += tm.edges[e].length;
    }
    if (sideLen[0] != sideLen[2] || sideLen[1] != sideLen[3] || sideLen[0] != P.length || sideLen[1] != P.width) {
      why << "patch " << p << ": opposite sides differ (" << sideLen[0] << ", " << sideLen[1] << ", " << sideLen[2]
          << ", " << sideLen[3] << ") for L = " << P.length << ", W = " << P.width;
      return why.str();
    }
    size_t loopEdges = 0;
    for (int k = 0; k < 4; ++k)
      loopEdges += P.sides[k].size();
    if (loopEdges != P.boundaryLoop.size()) return "patch " + std::to_string(p) + ": loop and sides disagree";
  }
  // Edges: one or two patches; boundary-only edges lie on the mesh boundary. T-joints: valence 3, regular vertex.
  std::vector<int> degree(nt, 0);
  for (size_t e = 0; e < tm.edges.size(); ++e) {
    const auto& E = tm.edges[e];
    if (E.v0 < 0 || E.v1 < 0 || E.v0 >= nt || E.v1 >= nt) return "edge with a bad endpoint";
    ++degree[E.v0];
    ++degree[E.v1];
    if (E.patches[1] < 0) {
      for (const auto& f : E.fineEdges)
        if (qm.adjacentQuad(f.quad, f.side) >= 0) return "interior edge " + std::to_string(e) + " has one patch";
    }
  }
  for (int v = 0; v < nt; ++v) {
    const auto& V = tm.vertices[v];
    if (V.type == TVertexType::TJoint) {
      if (degree[v] != 3 || V.valence != 3) return "T-joint " + std::to_string(v) + " does not have valence 3";
      if (V.onBoundary || valence[V.quadVertex] != 4) return "T-joint " + std::to_string(v) + " is not regular";
    }
    if (degree[v] != V.valence) {
      why << "T-mesh vertex " << v << " has " << degree[v] << " edge ends but valence " << V.valence;
      return why.str();
    }
  }
  // Connectivity: patches of one quad-mesh component are connected through shared edges.
  std::vector<int> parent(np);
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int x) {
    while (parent[x] != x)
      x = parent[x] = parent[parent[x]];
    return x;
  };
  for (const auto& E : tm.edges)
    if (E.patches[0] >= 0 && E.patches[1] >= 0) parent[find(E.patches[0])] = find(E.patches[1]);
  for (int q = 0; q < nq; ++q)
    for (int k = 0; k < 4; ++k) {
      const int n = qm.adjacentQuad(q, k);
      if (n >= 0 && find(tm.quadPatch[q].patch) != find(tm.quadPatch[n].patch))
        return "adjacent patches " + std::to_string(tm.quadPatch[q].patch) + " and " +
               std::to_string(tm.quadPatch[n].patch) + " share no T-mesh edge";
    }
  return {};
}

Eigen::Vector2d quadToPatch(const TMesh& tm, int q, double a, double b) {
  const auto& qp = tm.quadPatch[q];
  double s = a, t = b;
  switch (qp.rotation) {
  case 1:
    s = b;
    t = 1 - a;
    break;
  case 2:
    s = 1 - a;
    t = 1 - b;
    break;
  case 3:
    s = 1 - b;
    t = a;
    break;
  default:
    break;
  }
  return {qp.s + s, qp.t + t};
}

TrianglePatchMap mapTrianglesToPatches(const QuadMesh& qm, const TMesh& tm) {
  const int nf = int(qm.triangleQuad.size());
  TMESH_REQUIRE(qm.triangleCornerInQuad.rows() == 3 * nf && (nf == 0 || qm.triangleCornerInQuad.cols() == 2),
                "T-mesh: triangleCornerInQuad must be #F*3 by 2 (got " << qm.triangleCornerInQuad.rows() << " by "
                                                                       << qm.triangleCornerInQuad.cols() << ")");
  TrianglePatchMap out;
  out.patch = Eigen::VectorXi::Constant(nf, -1);
  out.st = RowMatrixXd::Zero(3 * nf, 2);
  for (int f = 0; f < nf; ++f) {
    const int q = qm.triangleQuad[f];
    if (q < 0 || q >= int(tm.quadPatch.size())) continue;
    out.patch[f] = tm.quadPatch[q].patch;
    for (int k = 0; k < 3; ++k) {
      Eigen::Vector2d st =
          quadToPatch(tm, q, qm.triangleCornerInQuad(3 * f + k, 0), qm.triangleCornerInQuad(3 * f + k, 1));
      out.st.row(3 * f + k) = st.transpose();
    }
  }
  return out;
}

std::vector<std::array<int, 2>> attachedTEdges(const QuadMesh& qm, const TMesh& tm, int patch, int side, bool regular) {
  TMESH_REQUIRE(patch >= 0 && patch < int(tm.patches.size()) && side >= 0 && side < 4,
                "attachedTEdges: no T-edge (" << patch << ", " << side << ")");
  const int ne = int(tm.edges.size());
  std::vector<int> parent(ne);
  std::iota(parent.begin(), parent.end(), 0);
  auto find = [&](int x) {
    while (parent[x] != x)
      x = parent[x] = parent[parent[x]];
    return x;
  };
  auto unite = [&](int a, int b) { parent[find(a)] = find(b); };
  // A: the edges of one T-edge belong together; two T-edges sharing an edge are then joined through it.
  for (const auto& P : tm.patches)
    for (int k = 0; k < 4; ++k)
      for (size_t i = 1; i < P.sides[k].size(); ++i)
        unite(P.sides[k][0], P.sides[k][i]);
  if (regular) {
    // RA: collinear edges meeting at a regular (cross) vertex. Two fine sides at a valence-4 vertex are collinear
    // iff they share no quad.
    std::vector<std::vector<std::pair<int, FineEdge>>> ends(tm.vertices.size());
    for (int e = 0; e < ne; ++e) {
      const auto& E = tm.edges[e];
      ends[E.v0].push_back({e, E.fineEdges.front()});
      ends[E.v1].push_back({e, E.fineEdges.back()});
    }
    for (size_t v = 0; v < tm.vertices.size(); ++v) {
      const auto& V = tm.vertices[v];
      if (V.type != TVertexType::Regular || V.onBoundary || V.valence != 4) continue;
      auto& list = ends[v];
      for (size_t i = 0; i < list.size(); ++i)
        for (size_t j = i + 1; j < list.size(); ++j) {
          const FineEdge a = list[i].second, b = list[j].second;
          const int a2 = qm.adjacentQuad(a.quad, a.side), b2 = qm.adjacentQuad(b.quad, b.side);
          if (a.quad != b.quad && a.quad != b2 && a2 != b.quad && a2 != b2) unite(list[i].first, list[j].first);
        }
    }
  }
  const int root = find(tm.patches[patch].sides[side].front());
  std::vector<std::array<int, 2>> out;
  for (int p = 0; p < int(tm.patches.size()); ++p)
    for (int k = 0; k < 4; ++k)
      if (find(tm.patches[p].sides[k].front()) == root) out.push_back({p, k});
  return out;
}

void writePatchesObj(const QuadMesh& qm, const TMesh& tm, const std::string& path) {
  std::ofstream out(path);
  TMESH_REQUIRE(out.good(), "cannot write " << path);
  out.precision(10);
  out << "# fine quads grouped by T-mesh patch; vt = patch-local (s, t)\n";
  for (int v = 0; v < qm.V.rows(); ++v)
    out << "v " << qm.V(v, 0) << ' ' << qm.V(v, 1) << ' ' << qm.V(v, 2) << '\n';
  int vt = 1;
  for (int p = 0; p < int(tm.patches.size()); ++p) {
    out << "g patch_" << p << '\n';
    for (int q : tm.patches[p].quads) {
      const auto& qp = tm.quadPatch[q];
      for (int c = 0; c < 4; ++c) {
        const int k = ((c - qp.rotation) % 4 + 4) % 4;
        out << "vt " << qp.s + kCornerS[k] << ' ' << qp.t + kCornerT[k] << '\n';
      }
      out << 'f';
      for (int c = 0; c < 4; ++c)
        out << ' ' << qm.Q(q, c) + 1 << '/' << vt + c;
      out << '\n';
      vt += 4;
    }
  }
  TMESH_CHECK(out.good(), "error while writing " << path);
}

void writeTMeshObj(const TMesh& tm, const std::string& path) {
  std::ofstream out(path);
  TMESH_REQUIRE(out.good(), "cannot write " << path);
  out.precision(10);
  out << "# T-mesh: one polygon per patch through its boundary loop (T-joints included)\n";
  for (const auto& v : tm.vertices)
    out << "v " << v.position.x() << ' ' << v.position.y() << ' ' << v.position.z() << '\n';
  for (const auto& P : tm.patches) {
    out << 'f';
    for (int v : P.boundaryLoop)
      out << ' ' << v + 1;
    out << '\n';
  }
  TMESH_CHECK(out.good(), "error while writing " << path);
}

nlohmann::ordered_json tmeshJson(const TMesh& tm) {
  nlohmann::ordered_json j;
  auto& verts = j["vertices"] = nlohmann::ordered_json::array();
  for (const auto& v : tm.vertices) {
    verts.push_back({{"position", {v.position.x(), v.position.y(), v.position.z()}},
                     {"type", tVertexTypeName(v.type)},
                     {"quadVertex", v.quadVertex},
                     {"valence", v.valence},
                     {"boundary", v.onBoundary}});
  }
  auto& patches = j["patches"] = nlohmann::ordered_json::array();
  for (const auto& P : tm.patches) {
    nlohmann::ordered_json p;
    p["corners"] = P.corners;
    p["boundaryLoop"] = P.boundaryLoop;
    p["L"] = P.length;
    p["W"] = P.width;
    p["aspect"] = P.aspect;
    p["quads"] = P.quads;
    patches.push_back(std::move(p));
  }
  auto& edges = j["edges"] = nlohmann::ordered_json::array();
  for (const auto& E : tm.edges)
    edges.push_back({{"vertices", {E.v0, E.v1}}, {"length", E.length}, {"patches", E.patches}});
  const auto& s = tm.stats;
  j["stats"] = {{"patches", s.patches},
                {"vertices", s.vertices},
                {"edges", s.edges},
                {"tJoints", s.tJoints},
                {"extraordinary", s.extraordinary},
                {"seeds", s.seeds},
                {"seedsSkipped", s.seedsSkipped},
                {"expectedSplitCells", s.expectedSplitCells},
                {"initialCells", s.initialCells},
                {"holes", s.holes},
                {"holesClosed", s.holesClosed},
                {"additionalCells", s.additionalCells},
                {"nonRectangularHoles", s.nonRectangularHoles},
                {"splitCells", s.splitCells},
                {"tJointsBeforeRegularization", s.tJointsBeforeRegularization},
                {"regularizationMoves", s.regularizationMoves},
                {"seconds", s.seconds}};
  return j;
}

} // namespace tmesh
