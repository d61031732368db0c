// Initial T-mesh construction on the fine quad mesh (Myles et al. 2010, Section 5.2): singularity cells expanded at
// constant parametric speed, hole closing with attached sets, splitting of the k-gonal cells into quads, and
// regularization of opposite-stem T-joint pairs with regularly attached sets.
#include "tmesh/tmesh.h"

#include <algorithm>
#include <chrono>
#include <climits>
#include <unordered_set>

namespace tmesh {

namespace {

uint64_t undirectedKey(const QuadMesh& qm, const FineEdge& e) {
  const int n = qm.adjacentQuad(e.quad, e.side);
  const int a = 4 * e.quad + e.side;
  if (n < 0) return uint64_t(a);
  const int b = 4 * n + qm.adjacentSide(e.quad, e.side);
  return uint64_t(std::min(a, b));
}

std::unordered_set<uint64_t> keySet(const QuadMesh& qm, const EdgeSet& set) {
  std::unordered_set<uint64_t> keys;
  for (const auto& e : set.edges)
    keys.insert(undirectedKey(qm, e));
  return keys;
}

// ---- regularization (Section 5.2, Figure 8b) ----
struct Regularizer {
  PatchLayout& L;
  const QuadMesh& qm;
  const ProgressCallback& progress;
  struct Candidate {
    int length = 0;
    FineEdge start; // line fine edge ending at the first T-joint (its back lateral side is the stem)
  };

  // From a line fine edge `e` ending at T-joint w (stem behind the line), walks to the next T-mesh vertex and
  // checks it is a T-joint with its stem in front. Fills the two stems as edges moving towards each other.
  bool candidateAt(const FineEdge& e, int& length, FineEdge& stem1, FineEdge& stem2) {
    const int B = e.quad, s = e.side;
    const int w = qm.Q(B, (s + 1) % 4);
    if (!L.isTJoint(w) || !L.isTBoundary(B, s)) return false;
    const int Fq = qm.adjacentQuad(B, s), sF = qm.adjacentSide(B, s);
    if (!L.isTBoundary(B, (s + 1) % 4) || L.isTBoundary(Fq, (sF + 3) % 4)) return false;
    FineEdge cur{qm.adjacentQuad(B, (s + 1) % 4), (qm.adjacentSide(B, (s + 1) % 4) + 1) % 4};
    if (!L.isTBoundary(cur.quad, cur.side)) return false;
    stem1 = {B, (s + 1) % 4};
    int len = 1;
    for (int guard = 0; guard < L.numQuads() * 4; ++guard) {
      const int cq = cur.quad, cs = cur.side;
      const int w2 = qm.Q(cq, (cs + 1) % 4);
      if (!L.vertexRegular(w2)) return false;
      const int F2 = qm.adjacentQuad(cq, cs), sF2 = qm.adjacentSide(cq, cs);
      const bool backLat = L.isTBoundary(cq, (cs + 1) % 4);
      const bool frontLat = L.isTBoundary(F2, (sF2 + 3) % 4);
      FineEdge next{qm.adjacentQuad(cq, (cs + 1) % 4), (qm.adjacentSide(cq, (cs + 1) % 4) + 1) % 4};
      const bool cont = L.isTBoundary(next.quad, next.side);
      if (!backLat && !frontLat) {
        if (!cont) return false;
        cur = next;
        ++len;
        continue;
      }
      if (backLat || !frontLat || !cont) return false;
      // Stem in front at w2: the edge across it, seen from the quad after w2, moves back towards w.
      stem2 = L.across({F2, (sF2 + 3) % 4});
      length = len;
      return true;
    }
    return false;
  }

  int run(int passes) {
    int total = 0;
    for (int pass = 0; pass < passes; ++pass) {
      std::vector<Candidate> cands;
      for (int w = 0; w < int(qm.V.rows()); ++w) {
        if (!L.isTJoint(w)) continue;
        for (int qc : L.vertexQuads(w)) {
          FineEdge e{qc / 4, (qc % 4 + 3) % 4};
          int len;
          FineEdge a, b;
          if (candidateAt(e, len, a, b)) cands.push_back({len, e});
        }
      }
      std::stable_sort(cands.begin(), cands.end(),
                       [](const Candidate& x, const Candidate& y) { return x.length < y.length; });
      int moves = 0;
      int tj = L.countTJoints();
      for (size_t ci = 0; ci < cands.size(); ++ci) {
        int d;
        FineEdge e1, e2;
        if (!candidateAt(cands[ci].start, d, e1, e2)) continue;
        EdgeSet c1 = L.attachedSet(e1, true), c2 = L.attachedSet(e2, true);
        if (c1.edges.empty() || c2.edges.empty()) continue;
        if (keySet(qm, c1).count(undirectedKey(qm, e2))) continue; // RA^c(e1) == RA^c(e2)
        const int d1max = L.maxMoveDistance(c1, d), d2max = L.maxMoveDistance(c2, d);
        if (d1max + d2max < d) continue;
        int d1 = std::min(d1max, d / 2), d2 = d - d1;
        if (d2 > d2max) {
          d2 = d2max;
          d1 = d - d2;
        }
        const size_t pos = L.mark();
        bool ok = L.moveEdgeSet(c1, d1);
        if (ok && d2 > 0) {
          EdgeSet c2b = L.attachedSet(e2, true);
          ok = !c2b.edges.empty() && L.moveEdgeSet(c2b, d2);
        }
        const int tjAfter = ok ? tj + L.tJointChangeSince(pos) : tj;
        if (!ok || tjAfter >= tj) {
          L.rollback(pos);
          continue;
        }
        tj = tjAfter;
        ++moves;
        if (ci % 16 == 0) reportProgress(progress, "tmesh", 0.7 + 0.25 * double(ci + 1) / double(cands.size()));
      }
      total += moves;
      if (moves == 0) break;
    }
    return total;
  }
};

// Sector frames of the quads around v in counter-clockwise order; for a boundary vertex the first sector has its
// +x axis on the boundary. Empty if the fan is inconsistent.
std::vector<std::array<int, 2>> sectorsAround(const PatchLayout& L, int v, bool boundary) {
  const QuadMesh& qm = L.quads();
  const auto& vq = L.vertexQuads(v);
  std::vector<std::array<int, 2>> out;
  if (vq.empty()) return out;
  int q = vq[0] / 4, c = vq[0] % 4;
  if (boundary) {
    // Rotate clockwise (across side c) until side c is on the boundary.
    for (int guard = 0; guard <= int(vq.size()); ++guard) {
      if (qm.adjacentQuad(q, c) < 0) break;
      const int nq = qm.adjacentQuad(q, c), ns = qm.adjacentSide(q, c);
      q = nq;
      c = (ns + 1) % 4; // in the neighbour, the shared side ends at v: v is corner ns + 1
    }
    if (qm.adjacentQuad(q, c) >= 0) return {};
  }
  const int q0 = q, c0 = c;
  for (int guard = 0; guard < int(vq.size()); ++guard) {
    out.push_back({q, (c + 1) % 4});
    const int nq = qm.adjacentQuad(q, (c + 3) % 4);
    if (nq < 0) break;
    const int ns = qm.adjacentSide(q, (c + 3) % 4);
    q = nq;
    c = ns;
    if (q == q0 && c == c0) break;
  }
  if (int(out.size()) != int(vq.size())) return {};
  if (!boundary && !(q == q0 && c == c0)) return {};
  return out;
}

// Quads of the strip in front of edge j of cell F (perpendicular to separatrix j); false if it leaves the mesh.
bool stripOfEdge(const PatchLayout& L, const LayoutFace& F, int j, std::vector<int>& strip) {
  const int k = int(F.sectorFrames.size());
  const int nsep = int(F.extent.size());
  strip.clear();
  // Sector j: column x = a_j, y in [0, a_{j+1}).
  if (j < k) {
    std::array<int, 2> fr = F.sectorFrames[j];
    for (int i = 0; i < F.extent[j]; ++i)
      if (!L.step(fr, 0)) return false;
    for (int y = 0; y < F.extent[(j + 1) % nsep]; ++y) {
      if (y > 0 && !L.step(fr, 1)) return false;
      strip.push_back(fr[0]);
    }
  }
  // Sector j-1: row y = a_j, x in [0, a_{j-1}).
  const bool hasPrev = F.seedOnBoundary ? j >= 1 : true;
  if (hasPrev) {
    const int jp = (j + k - 1) % k;
    std::array<int, 2> fr = F.sectorFrames[jp];
    for (int i = 0; i < F.extent[j]; ++i)
      if (!L.step(fr, 1)) return false;
    for (int x = 0; x < F.extent[jp]; ++x) {
      if (x > 0 && !L.step(fr, 0)) return false;
      strip.push_back(fr[0]);
    }
  }
  return true;
}

// Grows edge j of cell f by one strip of hole quads; false (layout unchanged) if the strip leaves the mesh, meets a
// labelled quad or itself, or the grown cell is not valid.
bool growCellEdge(PatchLayout& L, int f, int j, std::vector<int>& strip) {
  if (!stripOfEdge(L, L.faces()[f], j, strip)) return false;
  std::vector<int> sorted = strip;
  std::sort(sorted.begin(), sorted.end());
  if (std::adjacent_find(sorted.begin(), sorted.end()) != sorted.end()) return false;
  for (int q : strip)
    if (L.label()[q] >= 0) return false;
  const size_t pos = L.mark();
  for (int q : strip) L.setLabel(q, f);
  if (!L.validateGrownCell(f, j, strip)) {
    L.rollback(pos);
    L.validateFace(f); // restore the cached extents
    return false;
  }
  return true;
}

// Adds the one-ring cell of seed vertex v (one sector per quad around it, extents 1); -1 (layout unchanged, a
// rejected face left dead) if the fan is inconsistent (then `inconsistent` is set), a ring quad is labelled, or the
// cell is not valid.
int addSeedCell(PatchLayout& L, int v, bool& inconsistent) {
  const bool boundary = L.vertexOnBoundary(v);
  auto frames = sectorsAround(L, v, boundary);
  inconsistent = frames.empty();
  if (inconsistent) return -1;
  std::vector<int> ring;
  for (auto& f : frames) {
    if (L.label()[f[0]] >= 0) return -1;
    ring.push_back(f[0]);
  }
  LayoutFace face;
  face.kind = FaceKind::Cell;
  face.seedVertex = v;
  face.seedOnBoundary = boundary;
  face.sectorFrames = frames;
  face.extent.assign(boundary ? frames.size() + 1 : frames.size(), 1);
  const size_t pos = L.mark();
  const int id = L.addFace(face, ring);
  if (!L.validateFace(id)) {
    L.rollback(pos);
    L.killFace(id);
    return -1;
  }
  return id;
}

struct Builder {
  const QuadMesh& qm;
  const TMeshOptions& opt;
  const ProgressCallback& progress;
  PatchLayout L;
  TMeshStats stats;
  std::vector<std::string> warnings;
  std::vector<int> cells; // seed cells

  Builder(const QuadMesh& q, const TMeshOptions& o, const ProgressCallback& p) : qm(q), opt(o), progress(p), L(q) {}

  void seedCells() {
    std::vector<int> seeds;
    for (int v : qm.singularVertices) {
      if (v < 0 || v >= int(qm.V.rows()) || L.vertexQuads(v).empty()) continue;
      if (L.vertexOnBoundary(v)) {
        if (opt.seedBoundaryCorners && L.vertexQuads(v).size() >= 3) seeds.push_back(v);
      } else if (L.vertexQuads(v).size() != 4) {
        seeds.push_back(v);
      }
    }
    std::sort(seeds.begin(), seeds.end());
    seeds.erase(std::unique(seeds.begin(), seeds.end()), seeds.end());
    for (int v : seeds) {
      bool inconsistent = false;
      const int id = addSeedCell(L, v, inconsistent);
      if (inconsistent)
        warnings.push_back("T-mesh: inconsistent quad fan at vertex " + std::to_string(v) + "; not used as a seed");
      if (id < 0) {
        ++stats.seedsSkipped;
        continue;
      }
      cells.push_back(id);
      ++stats.seeds;
      stats.expectedSplitCells += int(L.faces()[id].sectorFrames.size());
    }
  }

  // ---- expansion ----
  void expandCells() {
    std::vector<std::vector<char>> active(cells.size());
    for (size_t i = 0; i < cells.size(); ++i)
      active[i].assign(L.faces()[cells[i]].extent.size(), 1);
    std::vector<int> strip;
    for (int round = 0;; ++round) {
      bool grew = false;
      for (size_t i = 0; i < cells.size(); ++i) {
        const int f = cells[i];
        for (size_t j = 0; j < active[i].size(); ++j) {
          if (!active[i][j]) continue;
          if (growCellEdge(L, f, int(j), strip))
            grew = true;
          else
            active[i][j] = 0;
        }
      }
      reportProgress(progress, "tmesh", 0.05 + 0.25 * (1.0 - 1.0 / (1.0 + round)));
      if (!grew) break;
    }
  }

  // ---- holes ----
  std::vector<int> holeComponent(int seed, std::vector<int>& comp, int id) {
    std::vector<int> out{seed};
    comp[seed] = id;
    for (size_t h = 0; h < out.size(); ++h) {
      const int q = out[h];
      for (int s = 0; s < 4; ++s) {
        const int n = qm.adjacentQuad(q, s);
        if (n < 0 || L.label()[n] >= 0 || comp[n] == id) continue;
        if (qm.sideIsFeature.size() && qm.sideIsFeature(q, s)) continue;
        comp[n] = id;
        out.push_back(n);
      }
    }
    return out;
  }

  // Rectangle test of a hole: origin frame, L, W (false if not a rectangle).
  bool holeRect(const std::vector<int>& hole, std::array<int, 2>& origin, int& len, int& wid) {
    LayoutFace face;
    face.kind = FaceKind::Rect;
    const size_t pos = L.mark();
    const int id = L.addFace(face, hole);
    const bool ok = L.validateFace(id);
    if (ok) {
      origin = L.faces()[id].origin;
      len = L.faces()[id].length;
      wid = L.faces()[id].width;
    }
    L.rollback(pos);
    L.killFace(id);
    return ok;
  }

  // Fine edges of one side of the hole rectangle, seen from outside (back = outside quad, front = hole quad).
  // side: 0 bottom (t = 0), 1 right, 2 top, 3 left. False if the side is on the mesh boundary.
  bool holeSide(std::array<int, 2> origin, int len, int wid, int side, std::vector<FineEdge>& out) {
    out.clear();
    std::array<int, 2> fr = origin;
    int count = (side % 2 == 0) ? len : wid;
    int along = (side % 2 == 0) ? 0 : 1;
    if (side == 1)
      for (int i = 0; i + 1 < len; ++i)
        L.step(fr, 0);
    if (side == 2)
      for (int i = 0; i + 1 < wid; ++i)
        L.step(fr, 1);
    const int exitDir = side == 0 ? 3 : side == 1 ? 0 : side == 2 ? 1 : 2;
    for (int i = 0; i < count; ++i) {
      if (i > 0) L.step(fr, along);
      FineEdge inside{fr[0], (fr[1] + exitDir) % 4};
      FineEdge outside = L.across(inside);
      if (outside.quad < 0) return false;
      out.push_back(outside);
    }
    return true;
  }

  bool setCovers(const EdgeSet& set, const std::vector<FineEdge>& edges) {
    auto keys = keySet(qm, set);
    for (const auto& e : edges)
      if (!keys.count(undirectedKey(qm, e))) return false;
    return true;
  }

  // Moves A^c(e1) and A^c(e2) towards each other by d in total (Section 5.2, Figure 8a). All or nothing.
  bool closeWithPair(const std::vector<FineEdge>& s1, const std::vector<FineEdge>& s2, int d,
                     const std::vector<int>& hole) {
    EdgeSet c1 = L.attachedSet(s1[0], false), c2 = L.attachedSet(s2[0], false);
    if (c1.edges.empty() || c2.edges.empty() || !setCovers(c1, s1) || !setCovers(c2, s2)) return false;
    if (keySet(qm, c1).count(undirectedKey(qm, s2[0]))) return false; // loop condition
    const int d1max = L.maxMoveDistance(c1, d), d2max = L.maxMoveDistance(c2, d);
    if (d1max + d2max < d) return false;
    int d1 = std::min(d1max, d / 2), d2 = d - d1;
    if (d2 > d2max) {
      d2 = d2max;
      d1 = d - d2;
    }
    const size_t pos = L.mark();
    if (!L.moveEdgeSet(c1, d1)) return false;
    if (d2 > 0) {
      EdgeSet c2b = L.attachedSet(s2[0], false);
      if (c2b.edges.empty() || !setCovers(c2b, s2) || !L.moveEdgeSet(c2b, d2)) {
        L.rollback(pos);
        return false;
      }
    }
    for (int q : hole)
      if (L.label()[q] < 0) {
        L.rollback(pos);
        return false;
      }
    return true;
  }

  bool closeHole(const std::vector<int>& hole, std::array<int, 2> origin, int len, int wid) {
    std::vector<FineEdge> side[4];
    bool ok[4];
    for (int s = 0; s < 4; ++s)
      ok[s] = holeSide(origin, len, wid, s, side[s]);
    // The pair along the longer dimension first (distance = the shorter one), then the other pair.
    const bool longX = len >= wid;
    const int pairs[2][2] = {{longX ? 0 : 1, longX ? 2 : 3}, {longX ? 1 : 0, longX ? 3 : 2}};
    const int dist[2] = {longX ? wid : len, longX ? len : wid};
    for (int p = 0; p < 2; ++p) {
      const int a = pairs[p][0], b = pairs[p][1];
      if (!ok[a] || !ok[b]) continue;
      if (closeWithPair(side[a], side[b], dist[p], hole)) return true;
    }
    return false;
  }

  // Greedy rectangle growth from a hole quad (fallback filling of holes that are not rectangles).
  int growRect(int seed) {
    LayoutFace face;
    face.kind = FaceKind::Rect;
    const int id = L.addFace(face, {seed});
    std::array<int, 2> origin{seed, 0};
    int len = 1, wid = 1;
    // A quad strip through the seed that closes on itself (around a torus or a cylinder) caps the extent at half
    // its length, so that the hole is split into balanced rectangles rather than one nearly closed rectangle and
    // strips one quad wide.
    int cap[2] = {INT_MAX, INT_MAX};
    for (int axis = 0; axis < 2; ++axis) {
      std::array<int, 2> fr = origin;
      for (int n = 1; n <= L.numQuads(); ++n) {
        if (!L.step(fr, axis)) break;
        if (fr == origin) {
          cap[axis] = std::max(1, (n + 1) / 2);
          break;
        }
      }
    }
    bool blocked[4] = {false, false, false, false};
    std::vector<int> strip;
    while (!(blocked[0] && blocked[1] && blocked[2] && blocked[3])) {
      for (int dir = 0; dir < 4; ++dir) {
        if (blocked[dir]) continue;
        if ((dir % 2 == 0 ? len : wid) >= cap[dir % 2]) {
          blocked[dir] = true;
          continue;
        }
        strip.clear();
        bool ok = true;
        std::array<int, 2> base = origin;
        if (dir == 0)
          for (int i = 0; i + 1 < len; ++i)
            L.step(base, 0);
        if (dir == 1)
          for (int i = 0; i + 1 < wid; ++i)
            L.step(base, 1);
        const int along = (dir % 2 == 0) ? 1 : 0;
        const int count = (dir % 2 == 0) ? wid : len;
        std::array<int, 2> newOrigin = origin;
        for (int i = 0; i < count && ok; ++i) {
          if (i > 0) L.step(base, along);
          std::array<int, 2> s = base;
          if (qm.sideIsFeature.size() && qm.sideIsFeature(s[0], (s[1] + dir) % 4)) ok = false;
          if (ok && !L.step(s, dir)) ok = false;
          if (ok && L.label()[s[0]] >= 0) ok = false;
          if (ok) strip.push_back(s[0]);
          if (ok && i == 0 && (dir == 2 || dir == 3)) newOrigin = s;
        }
        if (ok) {
          std::vector<int> sorted = strip;
          std::sort(sorted.begin(), sorted.end());
          ok = std::adjacent_find(sorted.begin(), sorted.end()) == sorted.end();
        }
        if (ok) {
          const size_t pos = L.mark();
          for (int q : strip)
            L.setLabel(q, id);
          if (!L.validateFace(id)) {
            L.rollback(pos);
            ok = false;
          }
        }
        if (!ok) {
          blocked[dir] = true;
          continue;
        }
        if (dir == 2 || dir == 3) origin = newOrigin;
        if (dir % 2 == 0)
          ++len;
        else
          ++wid;
      }
    }
    TMESH_CHECK(L.validateFace(id), "T-mesh: a fallback rectangle is invalid");
    return id;
  }

  void processHoles() {
    std::vector<int> comp(L.numQuads(), -1);
    std::vector<std::pair<int, int>> holes; // (size, representative)
    int nextId = 0;
    for (int q = 0; q < L.numQuads(); ++q) {
      if (L.label()[q] >= 0 || comp[q] >= 0) continue;
      auto h = holeComponent(q, comp, nextId++);
      holes.push_back({int(h.size()), q});
    }
    stats.holes = int(holes.size());
    std::sort(holes.begin(), holes.end());
    std::vector<int> comp2(L.numQuads(), -1);
    int id2 = 0;
    for (size_t i = 0; i < holes.size(); ++i) {
      const int rep = holes[i].second;
      if (L.label()[rep] >= 0) continue;
      auto hole = holeComponent(rep, comp2, id2++);
      std::array<int, 2> origin;
      int len = 0, wid = 0;
      if (!holeRect(hole, origin, len, wid)) {
        ++stats.nonRectangularHoles;
        continue; // filled by greedy rectangles below
      }
      if (opt.closeHoles && closeHole(hole, origin, len, wid)) {
        ++stats.holesClosed;
        continue;
      }
      LayoutFace face;
      face.kind = FaceKind::Rect;
      const int id = L.addFace(face, hole);
      TMESH_CHECK(L.validateFace(id), "T-mesh: additional cell for a rectangular hole is invalid");
      ++stats.additionalCells;
      reportProgress(progress, "tmesh", 0.3 + 0.3 * double(i + 1) / double(holes.size()));
    }
    for (int q = 0; q < L.numQuads(); ++q) {
      if (L.label()[q] >= 0) continue;
      growRect(q);
      ++stats.additionalCells;
    }
    stats.initialCells = stats.seeds + stats.additionalCells;
  }

  // ---- splitting the k-gonal cells into quads ----
  void splitCells() {
    for (int f : cells) {
      if (!L.faces()[f].alive) continue;
      TMESH_CHECK(L.validateFace(f), "T-mesh: cell " << f << " became invalid before splitting");
      const LayoutFace F = L.faces()[f];
      const int k = int(F.sectorFrames.size());
      const int nsep = int(F.extent.size());
      for (int j = 0; j < k; ++j) {
        const int len = F.extent[j], wid = F.extent[(j + 1) % nsep];
        std::vector<int> sector;
        std::array<int, 2> rowStart = F.sectorFrames[j];
        for (int y = 0; y < wid; ++y) {
          if (y > 0) L.step(rowStart, 1);
          std::array<int, 2> cur = rowStart;
          for (int x = 0; x < len; ++x) {
            if (x > 0) L.step(cur, 0);
            sector.push_back(cur[0]);
          }
        }
        LayoutFace face;
        face.kind = FaceKind::Rect;
        L.addFace(face, sector);
      }
      L.killFace(f);
    }
    int n = 0;
    for (int f = 0; f < int(L.faces().size()); ++f) {
      if (!L.faces()[f].alive || L.faces()[f].size == 0) continue;
      TMESH_CHECK(L.faces()[f].kind == FaceKind::Rect && L.validateFace(f),
                  "T-mesh: face " << f << " is not a rectangle after splitting");
      ++n;
    }
    stats.splitCells = n;
  }

  void regularize() {
    stats.tJointsBeforeRegularization = L.countTJoints();
    if (opt.regularize) stats.regularizationMoves = regularizeLayout(L, opt.regularizationPasses, progress);
  }

  // ---- rectangles that close on themselves ----
  /// The frame `steps` quads from `frame` in direction dir.
  std::array<int, 2> walk(std::array<int, 2> frame, int dir, int steps) const {
    for (int i = 0; i < steps; ++i) L.step(frame, dir);
    return frame;
  }

  /// A rectangle can close on itself where the grid is coarse against the surface (a strip once around a thin tube
  /// meets its own start at a vertex): its corners are then not four T-mesh vertices. Such a rectangle is split across
  /// its longer direction, and the halves again, until every part has four distinct corners.
  void splitClosedRects() {
    int splits = 0;
    for (int f = 0; f < int(L.faces().size()); ++f) { // the halves appended below are visited too
      if (!L.faces()[f].alive || L.faces()[f].size == 0 || L.faces()[f].kind != FaceKind::Rect) continue;
      if (!L.validateFace(f)) continue; // the final validation names it
      const LayoutFace F = L.faces()[f];
      if (L.rectCornersDistinct(F) || (F.length == 1 && F.width == 1)) continue;
      const int dir = F.length >= F.width ? 0 : 1; // split across the longer direction
      const int along = dir == 0 ? F.length : F.width, across = dir == 0 ? F.width : F.length;
      const int half = along / 2;
      std::vector<int> moved;
      std::array<int, 2> line = F.origin;
      for (int j = 0; j < across; ++j) {
        if (j > 0) L.step(line, 1 - dir);
        std::array<int, 2> cur = walk(line, dir, half);
        for (int i = half; i < along; ++i) {
          if (i > half) L.step(cur, dir);
          moved.push_back(cur[0]);
        }
      }
      for (int q : moved) L.setLabel(q, -1);
      LayoutFace part;
      part.kind = FaceKind::Rect;
      const int id = L.addFace(part, moved);
      L.setAnchor(f, F.origin[0]);
      L.setRect(f, F.origin, dir == 0 ? half : F.length, dir == 0 ? F.width : half);
      L.setRect(id, walk(F.origin, dir, half), dir == 0 ? F.length - half : F.length,
                dir == 0 ? F.width : F.width - half);
      ++splits;
      --f; // the first half again
    }
    if (splits > 0)
      warnings.push_back("T-mesh: " + std::to_string(splits) +
                         " rectangles closed on themselves (the grid is coarse there) and were split");
  }
};

} // namespace

int regularizeLayout(PatchLayout& layout, int passes, const ProgressCallback& progress) {
  Regularizer r{layout, layout.quads(), progress};
  return r.run(passes);
}

LayoutFace expandSingleCell(PatchLayout& layout, int v) {
  TMESH_REQUIRE(v >= 0 && v < int(layout.quads().V.rows()), "expandSingleCell: vertex " << v << " out of range");
  const size_t pos = layout.mark();
  const int faces = int(layout.faces().size());
  bool inconsistent = false;
  const int id = addSeedCell(layout, v, inconsistent);
  LayoutFace cell;
  if (id >= 0) {
    std::vector<char> active(layout.faces()[id].extent.size(), 1);
    std::vector<int> strip;
    for (bool grew = true; grew;) {
      grew = false;
      for (size_t j = 0; j < active.size(); ++j) {
        if (!active[j]) continue;
        if (growCellEdge(layout, id, int(j), strip))
          grew = true;
        else
          active[j] = 0;
      }
    }
    cell = layout.faces()[id];
  }
  layout.rollback(pos);
  layout.truncateFaces(faces);
  return cell;
}

TMesh buildInitialTMesh(const QuadMesh& quads, const TMeshOptions& options, const ProgressCallback& progress) {
  validate(options);
  const auto t0 = std::chrono::steady_clock::now();
  reportProgress(progress, "tmesh", 0.0);
  Builder b(quads, options, progress);
  b.seedCells();
  b.expandCells();
  b.processHoles();
  b.splitCells();
  b.regularize();
  b.splitClosedRects();
  TMesh result = tmeshFromLayout(b.L);
  TMeshStats s = b.stats;
  s.patches = result.stats.patches;
  s.vertices = result.stats.vertices;
  s.tJoints = result.stats.tJoints;
  s.extraordinary = result.stats.extraordinary;
  s.edges = result.stats.edges;
  s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  result.stats = s;
  result.warnings.insert(result.warnings.end(), b.warnings.begin(), b.warnings.end());
  if (options.validate) {
    const std::string why = validateTMesh(quads, result);
    TMESH_CHECK(why.empty(), "T-mesh validation failed: " << why);
  }
  reportProgress(progress, "tmesh", 1.0);
  return result;
}

} // namespace tmesh
