// Quad extraction, step (1): the mesh's topology and transitions, and the quantized corners made exactly consistent
// around every vertex.
#include "quad_mesh/extractor.h"

namespace tmesh::qex {

void Extractor::buildTopology() {
  const TriMesh& om = mesh_.om;
  nF_ = mesh_.numFaces();
  nV_ = mesh_.numVertices();
  nE_ = mesh_.numEdges();
  nbr_.assign(3 * nF_, -1);
  nbrLocal_.assign(3 * nF_, -1);
  edgeOf_.assign(3 * nF_, -1);
  xf_.assign(3 * nF_, Xf{});
  std::vector<int> heOf(3 * nF_, -1);
  auto localOf = [&](int f, int v) {
    for (int k = 0; k < 3; ++k)
      if (mesh_.F(f, k) == v) return k;
    TMESH_CHECK(false, "vertex " << v << " is not a corner of triangle " << f);
    return -1;
  };
  for (int f = 0; f < nF_; ++f) {
    for (auto h : om.fh_range(om.face_handle(f))) {
      int k = localOf(f, om.from_vertex_handle(h).idx());
      TMESH_CHECK(mesh_.F(f, (k + 1) % 3) == om.to_vertex_handle(h).idx(), "face " << f << " corner order mismatch");
      heOf[3 * f + k] = h.idx();
      edgeOf_[3 * f + k] = om.edge_handle(h).idx();
      auto oh = om.opposite_halfedge_handle(h);
      if (!om.is_boundary(oh)) {
        int g = om.face_handle(oh).idx();
        nbr_[3 * f + k] = g;
        nbrLocal_[3 * f + k] = localOf(g, om.from_vertex_handle(oh).idx());
      }
    }
  }
  // Transitions.
  TMESH_REQUIRE(int(param_.edgeRotation.size()) == nE_ && param_.edgeTranslation.rows() == nE_ &&
                    param_.edgeTranslation.cols() == 2,
                "quad extraction: the parametrization has " << param_.edgeRotation.size() << " edge rotations and "
                                                            << param_.edgeTranslation.rows() << " translations for "
                                                            << nE_ << " edges");
  std::vector<Xf> edgeXf(nE_);
  for (int e = 0; e < nE_; ++e) {
    double tx = param_.edgeTranslation(e, 0), ty = param_.edgeTranslation(e, 1);
    TMESH_REQUIRE(std::isfinite(tx) && std::isfinite(ty) && std::abs(tx) < kMaxCoordinate &&
                      std::abs(ty) < kMaxCoordinate && std::abs(tx - std::round(tx)) < 1e-6 &&
                      std::abs(ty - std::round(ty)) < 1e-6,
                  "quad extraction: the translation of edge " << e << " (" << tx << ", " << ty
                                                              << ") is not integer");
    edgeXf[e] = Xf{((param_.edgeRotation[e] % 4) + 4) % 4, P2{i64(std::llround(tx)) * kUnit, i64(std::llround(ty)) * kUnit}};
  }
  for (int f = 0; f < nF_; ++f)
    for (int k = 0; k < 3; ++k) {
      if (nbr_[3 * f + k] < 0) continue;
      int e = edgeOf_[3 * f + k];
      bool isH0 = om.halfedge_handle(om.edge_handle(e), 0).idx() == heOf[3 * f + k];
      xf_[3 * f + k] = isH0 ? edgeXf[e] : inverse(edgeXf[e]);
    }
  canonEdgeFace_.assign(nE_, -1);
  canonEdgeLocal_.assign(nE_, -1);
  for (int f = nF_ - 1; f >= 0; --f)
    for (int k = 0; k < 3; ++k) {
      int e = edgeOf_[3 * f + k];
      bool isH0 = om.halfedge_handle(om.edge_handle(e), 0).idx() == heOf[3 * f + k];
      if (canonEdgeFace_[e] < 0 || isH0) canonEdgeFace_[e] = f, canonEdgeLocal_[e] = k;
    }
  canonCorner_.assign(nV_, -1);
  for (int f = 0; f < nF_; ++f)
    for (int k = 0; k < 3; ++k) {
      int v = mesh_.F(f, k);
      if (canonCorner_[v] < 0 || nbr_[3 * f + k] < 0) canonCorner_[v] = 3 * f + k;
    }
  isFeature_.assign(nE_, 0);
  TMESH_REQUIRE(features_.isFeatureEdge.empty() || int(features_.isFeatureEdge.size()) == nE_,
                "quad extraction: features have " << features_.isFeatureEdge.size() << " edge flags for " << nE_
                                                  << " edges");
  for (int e = 0; e < nE_; ++e)
    isFeature_[e] = (!features_.isFeatureEdge.empty() && features_.isFeatureEdge[e]) ||
                    om.is_boundary(om.edge_handle(e));
}

void Extractor::quantize() {
  TMESH_REQUIRE(param_.uv.rows() == 3 * nF_ && param_.uv.cols() == 2,
                "quad extraction: uv must be #F*3 by 2, got " << param_.uv.rows() << " by " << param_.uv.cols());
  std::vector<P2> raw(3 * nF_);
  for (int i = 0; i < 3 * nF_; ++i) {
    double u = param_.uv(i, 0), v = param_.uv(i, 1);
    TMESH_REQUIRE(std::isfinite(u) && std::isfinite(v) && std::abs(u) < kMaxCoordinate &&
                      std::abs(v) < kMaxCoordinate,
                  "quad extraction: uv of corner " << i % 3 << " of triangle " << i / 3 << " is not finite or too large");
    raw[i] = P2{3 * i64(std::llround(std::ldexp(u, kDyadicBits))), 3 * i64(std::llround(std::ldexp(v, kDyadicBits)))};
  }
  c_.assign(3 * nF_, P2{});
  trivialHolonomy_.assign(nV_, 1);
  const i64 tolerance = kUnit / 1000; // 1e-3 parametric units between the input's uv and the exact transitions
  std::vector<std::pair<int, Xf>> fan;
  for (int v = 0; v < nV_; ++v) {
    int c0 = canonCorner_[v];
    if (c0 < 0) continue;
    int f = c0 / 3, k = c0 % 3;
    fan.clear();
    Xf acc;
    bool closed = false;
    for (int guard = 0;; ++guard) {
      TMESH_CHECK(guard <= 3 * nF_, "vertex " << v << ": fan walk does not end");
      fan.push_back({3 * f + k, acc});
      int e = 3 * f + (k + 2) % 3, g = nbr_[e];
      if (g < 0) break;
      acc = compose(xf_[e], acc);
      k = nbrLocal_[e];
      f = g;
      if (3 * f + k == c0) {
        closed = true;
        break;
      }
    }
    P2 p0 = raw[c0];
    if (closed) {
      const Xf& h = acc; // holonomy: start chart -> start chart after one turn
      if (h.r == 0) {
        TMESH_REQUIRE(h.t.x == 0 && h.t.y == 0, "quad extraction: the transitions around vertex "
                                                    << v << " do not close (translation without rotation)");
      } else {
        trivialHolonomy_[v] = 0;
        // Exact fixed point of p -> R^r p + t.
        i64 tx = h.t.x, ty = h.t.y;
        P2 fix2 = h.r == 2 ? P2{tx, ty} : h.r == 1 ? P2{tx - ty, tx + ty} : P2{tx + ty, ty - tx}; // 2 * fixed point
        TMESH_CHECK(fix2.x % 2 == 0 && fix2.y % 2 == 0, "vertex " << v << ": odd fixed point");
        P2 fix{fix2.x / 2, fix2.y / 2};
        TMESH_REQUIRE(std::abs(fix.x - p0.x) <= tolerance && std::abs(fix.y - p0.y) <= tolerance,
                      "quad extraction: cone vertex " << v << " is at uv (" << param_.uv(c0, 0) << ", "
                                                      << param_.uv(c0, 1) << ") but its transitions fix ("
                                                      << double(fix.x) / kUnit << ", " << double(fix.y) / kUnit
                                                      << ")");
        TMESH_REQUIRE(isGridPoint(fix), "quad extraction: cone vertex " << v << " is not at an integer uv ("
                                                                        << double(fix.x) / kUnit << ", "
                                                                        << double(fix.y) / kUnit << ")");
        p0 = fix;
      }
    }
    for (const auto& [ci, x] : fan) {
      P2 p = x(p0);
      TMESH_REQUIRE(std::abs(p.x - raw[ci].x) <= tolerance && std::abs(p.y - raw[ci].y) <= tolerance,
                    "quad extraction: corner " << ci % 3 << " of triangle " << ci / 3
                                               << " does not satisfy the edge transitions around vertex " << v);
      c_[ci] = p;
    }
  }
  markDefects();
  // Regular vertices: exactly 4 axis directions around an interior vertex (360 degrees) with trivial holonomy; on
  // the boundary, at most 4 (less than a full turn), so that "straight on" through them is unique.
  regular_.assign(nV_, 0);
  for (int v = 0; v < nV_; ++v) {
    int c0 = canonCorner_[v];
    if (c0 < 0) continue;
    int f = c0 / 3, k = c0 % 3, hits = 0;
    bool closed = false;
    for (int guard = 0;; ++guard) {
      TMESH_CHECK(guard <= 3 * nF_, "vertex " << v << ": fan walk does not end");
      for (int j = 0; j < 4; ++j) hits += inCone(f, k, axis(j)) != 0;
      int e = 3 * f + (k + 2) % 3, g = nbr_[e];
      if (g < 0) break;
      k = nbrLocal_[e];
      f = g;
      if (3 * f + k == c0) {
        closed = true;
        break;
      }
    }
    regular_[v] = !maskedVertex_[v] && (closed ? (trivialHolonomy_[v] && hits == 4) : hits <= 4);
  }
}

/// Triangles flipped or degenerate after quantization are left out of the grid (masked_): no grid point lies in their
/// closure and no iso-line trace enters it, so the cells around them are no quads and fillHoles closes the hole they
/// leave, as around any other parametrization defect. The vertices of those triangles (maskedVertex_) are no grid
/// points and no trace passes them; every other vertex has only positive triangles around it.
void Extractor::markDefects() {
  masked_.assign(size_t(nF_), 0);
  maskedVertex_.assign(size_t(nV_), 0);
  maskedTriangles_ = 0;
  for (int f = 0; f < nF_; ++f) {
    if (orient(corner(f, 0), corner(f, 1), corner(f, 2)) > 0) continue;
    masked_[size_t(f)] = 1;
    ++maskedTriangles_;
    for (int k = 0; k < 3; ++k) maskedVertex_[size_t(mesh_.F(f, k))] = 1;
  }
}

bool Extractor::growHoles(std::vector<Key>& excluded) const {
  if (maskedTriangles_ == 0) return false;
  const size_t before = excluded.size();
  for (int g : openHolePoints_)
    if (g < int(grid_.size())) excluded.push_back(gridKey_[size_t(g)]); // (not the boundary points of holes.cpp)
  std::sort(excluded.begin(), excluded.end());
  excluded.erase(std::unique(excluded.begin(), excluded.end()), excluded.end());
  return excluded.size() > before;
}

/// Whether L lies in the closure of a masked triangle (see markDefects).
bool Extractor::touchesMask(const Loc& L) const {
  if (maskedTriangles_ == 0) return false;
  if (masked_[size_t(L.f)]) return true;
  if (L.cls == 1) {
    const int g = nbr_[3 * L.f + L.idx];
    return g >= 0 && masked_[size_t(g)];
  }
  return L.cls == 2 && maskedVertex_[size_t(mesh_.F(L.f, L.idx))];
}

} // namespace tmesh::qex
