// Quad extraction: exact point location, the cones of corners, and traces of iso-line segments across triangles,
// through vertices, along edges and through seams.
#include "quad_mesh/extractor.h"

namespace tmesh::qex {

Loc Extractor::classify(int f, P2 p) const {
  int s[3], zeros = 0;
  for (int k = 0; k < 3; ++k) {
    s[k] = sgn(orient(corner(f, k), corner(f, k + 1), p));
    if (s[k] < 0) return Loc{f, -1, -1, p};
    zeros += s[k] == 0;
  }
  if (zeros == 0) return Loc{f, 0, -1, p};
  if (zeros == 1) {
    for (int k = 0; k < 3; ++k)
      if (s[k] == 0) return Loc{f, 1, k, p};
  }
  for (int k = 0; k < 3; ++k)
    if (s[k] == 0 && s[(k + 2) % 3] == 0) return Loc{f, 2, k, p};
  TMESH_CHECK(false, "degenerate triangle " << f);
  return Loc{};
}

/// Is direction d in the half-open cone of corner k of f, [edge to corner k+1, edge to corner k+2)?
/// 0 no, 1 strictly inside, 2 along the first edge, 3 along the last edge (only where that edge is a boundary).
int Extractor::inCone(int f, int k, P2 d) const {
  P2 o = corner(f, k), a = corner(f, k + 1) - o, b = corner(f, k + 2) - o;
  i128 ca = cross(a, d), cb = cross(d, b);
  if (ca > 0 && cb > 0) return 1;
  if (ca == 0 && dot(a, d) > 0) return 2;
  if (cb == 0 && dot(d, b) > 0) return nbr_[3 * f + (k + 2) % 3] < 0 ? 3 : 0;
  return 0;
}

/// Finds the triangle around the vertex at corner k of f whose cone holds d (given in f's chart), first
/// counter-clockwise from f (f included), then (unless ccwOnly) clockwise.
bool Extractor::fanSearch(int f0, int k0, P2 d, bool ccwOnly, int& fo, int& ko, Xf& xo, int& res) const {
  int f = f0, k = k0;
  Xf acc;
  bool hitBoundary = false;
  for (int guard = 0;; ++guard) {
    TMESH_CHECK(guard <= 3 * nF_, "fan search does not end");
    int r = inCone(f, k, acc.dir(d));
    if (r) {
      fo = f, ko = k, xo = acc, res = r;
      return true;
    }
    int e = 3 * f + (k + 2) % 3, g = nbr_[e];
    if (g < 0) {
      hitBoundary = true;
      break;
    }
    acc = compose(xf_[e], acc);
    k = nbrLocal_[e];
    f = g;
    if (f == f0 && k == k0) break;
  }
  if (ccwOnly || !hitBoundary) return false;
  f = f0, k = k0, acc = Xf{};
  for (int guard = 0;; ++guard) {
    TMESH_CHECK(guard <= 3 * nF_, "fan search does not end");
    int e = 3 * f + k, g = nbr_[e];
    if (g < 0) return false;
    acc = compose(xf_[e], acc);
    k = (nbrLocal_[e] + 1) % 3;
    f = g;
    int r = inCone(f, k, acc.dir(d));
    if (r) {
      fo = f, ko = k, xo = acc, res = r;
      return true;
    }
  }
}

void Extractor::setFromCone(Walk& w, int f, int k, int res) const {
  w.f = f;
  if (res == 1) {
    w.mode = 0;
  } else if (res == 2) {
    w.mode = 1, w.edge = k, w.target = (k + 1) % 3;
  } else {
    w.mode = 1, w.edge = (k + 2) % 3, w.target = (k + 2) % 3;
  }
}

/// The trace state for a segment leaving point `at` in direction d (chart of at.f): the triangle it starts into,
/// with the half-open conventions that give every direction exactly one triangle. False if d leaves the surface.
bool Extractor::canonicalStart(const Loc& at, P2 d, bool ccwOnly, Walk& w) const {
  w = Walk{};
  w.X = at.p;
  w.Y = at.p + d;
  const int f = at.f;
  auto moveTo = [&](int e) {
    const Xf& x = xf_[e];
    w.X = x(w.X), w.Y = x(w.Y), w.acc = compose(x, w.acc);
    w.f = nbr_[e];
  };
  if (at.cls == 0) {
    w.f = f, w.mode = 0;
    return true;
  }
  if (at.cls == 1) {
    int k = at.idx, e = 3 * f + k;
    P2 ed = corner(f, k + 1) - corner(f, k);
    i128 cr = cross(ed, d);
    if (cr > 0) {
      w.f = f, w.mode = 0;
    } else if (cr == 0) {
      if (dot(ed, d) > 0) {
        w.f = f, w.mode = 1, w.edge = k, w.target = (k + 1) % 3;
      } else if (nbr_[e] >= 0) {
        int j = nbrLocal_[e];
        moveTo(e);
        w.mode = 1, w.edge = j, w.target = (j + 1) % 3;
      } else {
        w.f = f, w.mode = 1, w.edge = k, w.target = k;
      }
    } else {
      if (nbr_[e] < 0) return false;
      moveTo(e);
      w.mode = 0;
    }
    return true;
  }
  TMESH_CHECK(at.cls == 2, "bad location");
  int fo, ko, res;
  Xf xo;
  if (!fanSearch(f, at.idx, d, ccwOnly, fo, ko, xo, res)) return false;
  w.X = xo(w.X), w.Y = xo(w.Y), w.acc = xo;
  setFromCone(w, fo, ko, res);
  return true;
}

/// Continues a trace straight through the vertex at corner k of w.f (a regular vertex: trivial holonomy).
bool Extractor::passVertex(Walk& w, int k) const {
  // Through a cone or a vertex of 720 degrees "straight on" is ambiguous: only next to parametrization defects
  // (cones are at grid points, where traces end); the trace then counts as dangling.
  if (!regular_[mesh_.F(w.f, k)]) return false;
  int fo, ko, res;
  Xf xo;
  if (!fanSearch(w.f, k, w.Y - w.X, false, fo, ko, xo, res)) return false;
  w.X = xo(w.X), w.Y = xo(w.Y), w.acc = compose(xo, w.acc);
  setFromCone(w, fo, ko, res);
  return true;
}

/// Traces the segment of w to its end; false if it leaves the surface. Appends the triangles whose interior it
/// crosses to `crossed`.
bool Extractor::trace(Walk w, TraceOut& out, std::vector<int>* crossed) const {
  bool allFeature = true, allBoundary = true;
  for (int guard = 0;; ++guard) {
    TMESH_CHECK(guard <= 4 * nF_ + 16, "iso-line trace does not end");
    if (w.mode == 0 ? masked_[size_t(w.f)] : edgeTouchesMask(w.f, w.edge)) return false; // markDefects
    if (w.mode == 0) {
      allFeature = allBoundary = false;
      if (crossed) crossed->push_back(w.f);
      Loc ly = classify(w.f, w.Y);
      if (ly.cls >= 0) {
        if (touchesMask(ly)) return false;
        out.end = ly, out.dir = w.Y - w.X, out.acc = w.acc, out.feature = out.boundary = false;
        return true;
      }
      int s[3];
      for (int i = 0; i < 3; ++i) s[i] = sgn(orient(w.X, w.Y, corner(w.f, i)));
      int exitEdge = -1, exitVertex = -1;
      for (int i = 0; i < 3; ++i) {
        int i1 = (i + 1) % 3, i2 = (i + 2) % 3;
        if (s[i] < 0 && s[i1] > 0) exitEdge = i;
        if (s[i2] < 0 && s[i] == 0 && s[i1] > 0) exitVertex = i;
      }
      if (exitEdge >= 0) {
        int e = 3 * w.f + exitEdge;
        if (nbr_[e] < 0) return false;
        const Xf& x = xf_[e];
        w.X = x(w.X), w.Y = x(w.Y), w.acc = compose(x, w.acc);
        w.f = nbr_[e];
      } else {
        TMESH_CHECK(exitVertex >= 0, "iso-line trace: no exit from triangle " << w.f);
        if (!passVertex(w, exitVertex)) return false;
      }
    } else {
      int k = w.edge, m = w.target, o = (m == (k + 1) % 3) ? k : (k + 1) % 3;
      allFeature = allFeature && isFeature_[edgeOf_[3 * w.f + k]];
      allBoundary = allBoundary && nbr_[3 * w.f + k] < 0;
      P2 cm = corner(w.f, m), ed = cm - corner(w.f, o);
      i128 dy = dot(w.Y - cm, ed);
      if (dy <= 0) {
        out.end = dy < 0 ? Loc{w.f, 1, k, w.Y} : Loc{w.f, 2, m, w.Y};
        if (touchesMask(out.end)) return false;
        out.dir = w.Y - w.X, out.acc = w.acc, out.feature = allFeature, out.boundary = allBoundary;
        return true;
      }
      if (!passVertex(w, m)) return false;
    }
  }
}

Key Extractor::keyOf(const Loc& L) const {
  if (L.cls == 0) return Key{0, L.f, L.p.x, L.p.y};
  if (L.cls == 1) {
    int e = edgeOf_[3 * L.f + L.idx];
    P2 p = L.f == canonEdgeFace_[e] ? L.p : xf_[3 * L.f + L.idx](L.p);
    return Key{1, e, p.x, p.y};
  }
  return Key{2, mesh_.F(L.f, L.idx), 0, 0};
}

/// Chart change from L.f to the chart of L's key owner (for vertices: through the fan, regular vertices only).
Xf Extractor::toKeyChart(const Loc& L) const {
  if (L.cls == 0) return Xf{};
  if (L.cls == 1) {
    int e = edgeOf_[3 * L.f + L.idx];
    return L.f == canonEdgeFace_[e] ? Xf{} : xf_[3 * L.f + L.idx];
  }
  int v = mesh_.F(L.f, L.idx);
  TMESH_CHECK(trivialHolonomy_[v], "chart change around cone vertex " << v);
  // (fanTransform is well defined wherever the holonomy is trivial, whatever the angle.)
  return fanTransform(L.f, L.idx, canonCorner_[v]);
}

Xf Extractor::fanTransform(int f0, int k0, int target) const {
  int f = f0, k = k0;
  Xf acc;
  for (int guard = 0;; ++guard) {
    TMESH_CHECK(guard <= 3 * nF_, "fan walk does not end");
    if (3 * f + k == target) return acc;
    int e = 3 * f + (k + 2) % 3, g = nbr_[e];
    if (g < 0) break;
    acc = compose(xf_[e], acc);
    k = nbrLocal_[e];
    f = g;
    if (f == f0 && k == k0) break;
  }
  f = f0, k = k0, acc = Xf{};
  for (int guard = 0;; ++guard) {
    TMESH_CHECK(guard <= 3 * nF_, "fan walk does not end");
    int e = 3 * f + k, g = nbr_[e];
    TMESH_CHECK(g >= 0, "fan walk: corner not found");
    acc = compose(xf_[e], acc);
    k = (nbrLocal_[e] + 1) % 3;
    f = g;
    if (3 * f + k == target) return acc;
  }
}

} // namespace tmesh::qex
