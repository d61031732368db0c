// Quad extraction, steps (2) and (3): the grid points and their outgoing iso-line directions (slots).
#include "quad_mesh/extractor.h"

namespace tmesh::qex {

void Extractor::findGridPoints() {
  auto add = [&](const Key& key, const Loc& loc) {
    if (!excluded_.empty() && isExcluded(key)) return;
    GridVertex g;
    g.loc = loc;
    grid_.push_back(g);
    gridKey_.push_back(key);
  };
  // Vertices at integer points.
  vertexGrid_.assign(nV_, -1);
  for (int v = 0; v < nV_; ++v) {
    int c0 = canonCorner_[v];
    if (c0 < 0 || !isGridPoint(c_[c0]) || maskedVertex_[size_t(v)] || (!excluded_.empty() && isExcluded(Key{2, v, 0, 0})))
      continue;
    vertexGrid_[v] = int(grid_.size());
    add(Key{2, v, 0, 0}, Loc{c0 / 3, 2, c0 % 3, c_[c0]});
  }
  // Points inside triangles and on edges (each edge's points in the chart of its canonical triangle). Each (i, j) is
  // classified once per triangle, so no key repeats.
  faceGridBegin_.assign(size_t(nF_) + 1, int(grid_.size()));
  for (int f = 0; f < nF_; ++f) {
    faceGridBegin_[f] = int(grid_.size());
    if (f % 4096 == 0) reportProgress(progress_, "quad extraction", 0.02 + 0.08 * f / nF_);
    if (masked_[size_t(f)]) continue;
    P2 a = corner(f, 0), b = corner(f, 1), c = corner(f, 2);
    i64 i0 = -floorDiv(-std::min({a.x, b.x, c.x}), kUnit), i1 = floorDiv(std::max({a.x, b.x, c.x}), kUnit);
    i64 j0 = -floorDiv(-std::min({a.y, b.y, c.y}), kUnit), j1 = floorDiv(std::max({a.y, b.y, c.y}), kUnit);
    for (i64 i = i0; i <= i1; ++i)
      for (i64 j = j0; j <= j1; ++j) {
        P2 p{i * kUnit, j * kUnit};
        Loc L = classify(f, p);
        if (L.cls == 0) add(Key{0, f, p.x, p.y}, L);
        else if (L.cls == 1 && canonEdgeFace_[edgeOf_[3 * f + L.idx]] == f && !touchesMask(L))
          add(Key{1, edgeOf_[3 * f + L.idx], p.x, p.y}, L);
      }
  }
  faceGridBegin_[nF_] = int(grid_.size());
}

/// The grid point at L (-1 if none): the vertex's, or one of those found in the triangle owning L's key.
int Extractor::gridPointAt(const Loc& L) const {
  const Key key = keyOf(L);
  if (key.type == 2) return vertexGrid_[key.id];
  const int f = ownerOf(key);
  for (int g = faceGridBegin_[f]; g < faceGridBegin_[f + 1]; ++g)
    if (gridKey_[g] == key) return g;
  return -1;
}

/// Outgoing iso-line directions of grid vertex g, counter-clockwise, and which sectors between them are quad corners.
void Extractor::addSlots(int g) {
  GridVertex& gv = grid_[g];
  gv.slotBegin = int(slots_.size());
  const Loc& L = gv.loc;
  if (L.cls == 0 || L.cls == 1) {
    int dirs[4], n = 0;
    for (int j = 0; j < 4; ++j) {
      Slot s;
      if (!canonicalStart(L, axis(j), true, s.start)) continue;
      s.at = classify(s.start.f, s.start.X);
      s.dir = s.start.Y - s.start.X;
      slots_.push_back(s);
      dirs[n++] = j;
    }
    for (int i = 0; i < n; ++i)
      sectorValid_.push_back(n > 1 && ((dirs[(i + 1) % n] - dirs[i] + 4) % 4) == 1 ? kSectorQuad : kSectorExterior);
  } else {
    // Fan of the vertex counter-clockwise from its canonical corner (clockwise-most on the boundary).
    struct Item {
      int fanIndex, dirIndex;
    };
    std::vector<Item> items;
    std::vector<int> fanRot;
    int c0 = canonCorner_[mesh_.F(L.f, L.idx)];
    int f = c0 / 3, k = c0 % 3;
    Xf acc;
    bool closed = false;
    for (int guard = 0;; ++guard) {
      TMESH_CHECK(guard <= 3 * nF_, "fan walk does not end");
      int m = int(fanRot.size());
      fanRot.push_back(acc.r);
      int nf = 0;
      P2 p = corner(f, k);
      for (int j = 0; j < 4; ++j) {
        int res = inCone(f, k, axis(j));
        if (!res) continue;
        ++nf;
        Slot s;
        s.at = Loc{f, 2, k, p};
        s.dir = axis(j);
        s.start.X = p, s.start.Y = p + s.dir;
        setFromCone(s.start, f, k, res);
        slots_.push_back(s);
      }
      // Order within the cone (< 180 degrees) counter-clockwise.
      int base = int(slots_.size()) - nf;
      std::sort(slots_.begin() + base, slots_.end(),
                [](const Slot& s1, const Slot& s2) { return cross(s1.dir, s2.dir) > 0; });
      for (int i = 0; i < nf; ++i) items.push_back(Item{m, axisIndex(slots_[base + i].dir)});
      int e = 3 * f + (k + 2) % 3, gn = nbr_[e];
      if (gn < 0) break;
      acc = compose(xf_[e], acc);
      k = nbrLocal_[e];
      f = gn;
      if (3 * f + k == c0) {
        closed = true;
        break;
      }
    }
    int holonomy = acc.r; // after a full turn (only used when closed)
    int n = int(items.size());
    for (int i = 0; i < n; ++i) {
      const Item& a = items[i];
      const Item& b = items[(i + 1) % n];
      bool wrap = i + 1 == n;
      if (wrap && !closed) {
        sectorValid_.push_back(kSectorExterior);
        continue;
      }
      int rotAB = fanRot[b.fanIndex] - fanRot[a.fanIndex] + (wrap ? holonomy : 0);
      bool quad = n > 1 && (((b.dirIndex - a.dirIndex - rotAB) % 4) + 4) % 4 == 1;
      sectorValid_.push_back(quad ? kSectorQuad : kSectorDegenerate);
    }
  }
  gv.slotCount = int(slots_.size()) - gv.slotBegin;
  slotOwner_.resize(slots_.size(), g);
}

} // namespace tmesh::qex
