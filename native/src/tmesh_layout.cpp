// PatchLayout: fine-quad face labels, face validation, attached sets and field-aligned edge moves
// (Myles et al. 2010, Section 5.1).
#include "tmesh/tmesh.h"

#include "detail/quarter_turns.h"

#include <algorithm>

namespace tmesh {

using detail::mod4;

PatchLayout::PatchLayout(const QuadMesh& quads) : quads_(&quads) {
  const int nq = int(quads.Q.rows());
  const int nv = int(quads.V.rows());
  TMESH_REQUIRE(quads.adjacentQuad.rows() == nq && quads.adjacentSide.rows() == nq &&
                    (nq == 0 || (quads.adjacentQuad.cols() == 4 && quads.adjacentSide.cols() == 4)),
                "T-mesh: the quad mesh has no adjacency (call computeQuadTopology first)");
  TMESH_REQUIRE(quads.sideIsFeature.size() == 0 ||
                    (quads.sideIsFeature.rows() == nq && quads.sideIsFeature.cols() == 4),
                "T-mesh: sideIsFeature must be #Q by 4 (got " << quads.sideIsFeature.rows() << " by "
                                                              << quads.sideIsFeature.cols() << ")");
  label_.assign(nq, -1);
  onBoundary_.assign(nv, 0);
  vertexQuads_.assign(nv, {});
  stamp_.assign(nq, 0);
  for (int q = 0; q < nq; ++q) {
    for (int c = 0; c < 4; ++c) {
      int v = quads.Q(q, c);
      TMESH_REQUIRE(v >= 0 && v < nv, "T-mesh: quad " << q << " has a corner out of range");
      vertexQuads_[v].push_back(4 * q + c);
      if (quads.adjacentQuad(q, c) < 0) {
        onBoundary_[v] = 1;
        onBoundary_[quads.Q(q, (c + 1) % 4)] = 1;
      }
    }
  }
}

bool PatchLayout::vertexRegular(int v) const {
  return !onBoundary_[v] && vertexQuads_[v].size() == 4;
}

int PatchLayout::addFace(const LayoutFace& face, const std::vector<int>& quads) {
  int id = int(faces_.size());
  faces_.push_back(face);
  labelChanges_.push_back(0);
  shapeRecordedAt_.push_back(UINT64_MAX);
  faces_.back().size = 0;
  faces_.back().alive = true;
  faces_.back().anyQuad = quads.empty() ? -1 : quads.front();
  for (int q : quads)
    setLabel(q, id);
  if (!quads.empty()) faces_[id].anyQuad = quads.front();
  return id;
}

void PatchLayout::setLabel(int q, int face) {
  int old = label_[q];
  if (old == face) return;
  // The undo entry keeps both faces' anchors so that rollback restores them exactly.
  int anchorOld = old >= 0 ? faces_[old].anyQuad : -1;
  int anchorNew = face >= 0 ? faces_[face].anyQuad : -1;
  undo_.push_back({q, old});
  undoAnchors_.push_back({anchorOld, anchorNew, face});
  if (old >= 0) {
    --faces_[old].size;
    ++labelChanges_[old];
  }
  if (face >= 0) {
    ++faces_[face].size;
    ++labelChanges_[face];
    faces_[face].anyQuad = q;
  }
  label_[q] = face;
}

void PatchLayout::rollback(size_t pos) {
  while (undo_.size() > pos) {
    auto [q, old] = undo_.back();
    auto anchors = undoAnchors_.back();
    undo_.pop_back();
    undoAnchors_.pop_back();
    int cur = label_[q];
    if (cur >= 0) {
      --faces_[cur].size;
      ++labelChanges_[cur];
      faces_[cur].anyQuad = anchors[1];
    }
    if (old >= 0) {
      ++faces_[old].size;
      ++labelChanges_[old];
      faces_[old].anyQuad = anchors[0];
    }
    label_[q] = old;
  }
}

void PatchLayout::killFace(int face) {
  TMESH_CHECK(faces_[face].size == 0,
              "T-mesh: killing face " << face << " that still has " << faces_[face].size << " quads");
  faces_[face].alive = false;
}

void PatchLayout::setAnchor(int face, int q) {
  TMESH_CHECK(face >= 0 && face < int(faces_.size()) && q >= 0 && q < numQuads() && label_[q] == face,
              "T-mesh: quad " << q << " is not in face " << face);
  faces_[face].anyQuad = q;
}

void PatchLayout::setRect(int face, const std::array<int, 2>& origin, int length, int width) {
  TMESH_CHECK(face >= 0 && face < int(faces_.size()) && faces_[face].kind == FaceKind::Rect && length > 0 &&
                  width > 0 && int64_t(length) * width == faces_[face].size && label_[origin[0]] == face,
              "T-mesh: setRect(" << face << ") does not match the face");
  recordRect(face, origin, length, width);
}

void PatchLayout::recordRect(int face, const std::array<int, 2>& origin, int length, int width) {
  faces_[face].origin = origin;
  faces_[face].length = length;
  faces_[face].width = width;
  shapeRecordedAt_[face] = labelChanges_[face];
}

bool PatchLayout::rectCurrent(int face) const {
  return faces_[face].kind == FaceKind::Rect && shapeCurrent(face);
}

bool PatchLayout::shapeCurrent(int face) const { return shapeRecordedAt_[face] == labelChanges_[face]; }

void PatchLayout::truncateFaces(int count) {
  TMESH_REQUIRE(count >= 0 && count <= int(faces_.size()), "T-mesh: truncateFaces(" << count << ") out of range");
  for (int f = count; f < int(faces_.size()); ++f)
    TMESH_CHECK(faces_[f].size == 0, "T-mesh: dropping face " << f << " that still has " << faces_[f].size << " quads");
  faces_.resize(count);
  labelChanges_.resize(count);
  shapeRecordedAt_.resize(count);
}

int PatchLayout::frameCorner(const std::array<int, 2>& frame, int a, int b) const {
  const int sa = mod4(frame[1] + a), sb = mod4(frame[1] + b);
  return quads_->Q(frame[0], mod4(sb - sa) == 1 ? sb : sa); // side k runs from corner k to corner k + 1
}

bool PatchLayout::rectCornersDistinct(const LayoutFace& F) const {
  std::array<int, 2> c10 = F.origin, c01 = F.origin;
  for (int k = 1; k < F.length; ++k) step(c10, 0);
  for (int k = 1; k < F.width; ++k) step(c01, 1);
  std::array<int, 2> c11 = c10;
  for (int k = 1; k < F.width; ++k) step(c11, 1);
  const int c[4] = {frameCorner(F.origin, 2, 3), frameCorner(c10, 0, 3), frameCorner(c11, 0, 1),
                    frameCorner(c01, 2, 1)};
  for (int a = 0; a < 4; ++a)
    for (int b = a + 1; b < 4; ++b)
      if (c[a] == c[b]) return false;
  return true;
}

bool PatchLayout::step(std::array<int, 2>& frame, int dir) const {
  const int exit = mod4(frame[1] + dir);
  const int nq = quads_->adjacentQuad(frame[0], exit);
  if (nq < 0) return false;
  const int ns = quads_->adjacentSide(frame[0], exit);
  frame = {nq, mod4(ns + 2 - dir)};
  return true;
}

bool PatchLayout::isTBoundary(int q, int side) const {
  const int n = quads_->adjacentQuad(q, side);
  if (n < 0) return true;
  if (quads_->sideIsFeature.size() && quads_->sideIsFeature(q, side)) return true;
  return label_[q] != label_[n];
}

FineEdge PatchLayout::across(const FineEdge& e) const {
  return {quads_->adjacentQuad(e.quad, e.side), quads_->adjacentSide(e.quad, e.side)};
}

bool PatchLayout::validateFace(int face) {
  if (face < 0 || face >= int(faces_.size()) || !faces_[face].alive) return false;
  if (faces_[face].size <= 0) return false;
  return faces_[face].kind == FaceKind::Rect ? validateRect(face) : validateCell(face);
}

namespace {
bool isFeature(const QuadMesh& qm, int q, int s) {
  return qm.sideIsFeature.size() && qm.sideIsFeature(q, s);
}
} // namespace

// Walks an L x W grid from `origin` and checks it is made of distinct quads of label f with consistent adjacency,
// regular interior vertices and no interior feature sides. Appends the grid frames (row-major) to `grid`.
// Stamps the quads with stampValue_ (so several grids of one face can be checked for overlap).
namespace {
struct GridCheck {
  const PatchLayout& L;
  const QuadMesh& qm;
  std::vector<int>& stamp;
  int stampValue;
  bool run(std::array<int, 2> origin, int len, int wid, int f, std::vector<std::array<int, 2>>& grid) {
    const auto& label = L.label();
    grid.resize(size_t(len) * wid);
    std::array<int, 2> rowStart = origin;
    for (int y = 0; y < wid; ++y) {
      if (y > 0 && !L.step(rowStart, 1)) return false;
      std::array<int, 2> cur = rowStart;
      for (int x = 0; x < len; ++x) {
        if (x > 0 && !L.step(cur, 0)) return false;
        const int q = cur[0];
        if (label[q] != f || stamp[q] == stampValue) return false;
        stamp[q] = stampValue;
        grid[size_t(y) * len + x] = cur;
      }
    }
    for (int y = 0; y < wid; ++y) {
      for (int x = 0; x < len; ++x) {
        const auto& g = grid[size_t(y) * len + x];
        if (x + 1 < len && isFeature(qm, g[0], g[1])) return false;
        if (y + 1 < wid) {
          if (isFeature(qm, g[0], (g[1] + 1) % 4)) return false;
          std::array<int, 2> up = g;
          if (!L.step(up, 1) || up != grid[size_t(y + 1) * len + x]) return false;
        }
        if (x + 1 < len && y + 1 < wid && !L.vertexRegular(qm.Q(g[0], (g[1] + 1) % 4))) return false;
      }
    }
    return true;
  }
};

int sameLabelAdjacencies(const PatchLayout& L, const std::vector<std::array<int, 2>>& grid, int f) {
  const auto& qm = L.quads();
  int count = 0;
  for (const auto& g : grid)
    for (int s = 0; s < 4; ++s) {
      int n = qm.adjacentQuad(g[0], s);
      if (n >= 0 && L.label()[n] == f) ++count;
    }
  return count;
}
} // namespace

bool PatchLayout::validateRect(int f) {
  LayoutFace& F = faces_[f];
  const int size = F.size;
  if (F.anyQuad < 0 || label_[F.anyQuad] != f) return false;
  auto sameStep = [&](std::array<int, 2>& fr, int dir) {
    if (isFeature(*quads_, fr[0], mod4(fr[1] + dir))) return false;
    std::array<int, 2> g = fr;
    if (!step(g, dir) || label_[g[0]] != f) return false;
    fr = g;
    return true;
  };
  std::array<int, 2> corner{F.anyQuad, 0};
  int guard = 0;
  while (sameStep(corner, 2))
    if (++guard > size) return false;
  guard = 0;
  while (sameStep(corner, 3))
    if (++guard > size) return false;
  int len = 1, wid = 1;
  std::array<int, 2> cur = corner;
  while (sameStep(cur, 0))
    if (++len > size) return false;
  cur = corner;
  while (sameStep(cur, 1))
    if (++wid > size) return false;
  if (int64_t(len) * wid != size) return false;
  ++stampValue_;
  std::vector<std::array<int, 2>> grid;
  GridCheck check{*this, *quads_, stamp_, stampValue_};
  if (!check.run(corner, len, wid, f, grid)) return false;
  if (sameLabelAdjacencies(*this, grid, f) != 2 * (len * (wid - 1) + wid * (len - 1))) return false;
  recordRect(f, corner, len, wid);
  return true;
}

// One step of stepSet for a Rect face whose recorded rectangle was current before the step: the crossed fine edges
// (back quad and side for a face that grows across them, front quad and side for one that shrinks) must be exactly
// one side of the rectangle; then only that side's row and the new row are checked (what validateRect would find
// different from the rectangle it checked before), in O(side length) instead of O(area). Records the rectangle as
// validateRect would (origin and orientation from the frame of the face's anchor quad). False: not such a step
// (the caller validates in full).
bool PatchLayout::stepRect(int f, const std::vector<FineEdge>& crossed, bool grows) {
  const LayoutFace& F = faces_[f];
  const int L = F.length, W = F.width, n = int(crossed.size());
  static constexpr int kOut[4] = {3, 0, 1, 2}; // grid direction leaving side j (0: -y, 1: +x, 2: +y, 3: -x)
  std::vector<std::array<int, 2>> row, next;
  for (int j = 0; j < 4; ++j) {
    const int along = (j == 0 || j == 2) ? 0 : 1;
    if ((along == 0 ? L : W) != n) continue;
    // Side j's row, in order along +x (j = 0, 2) or +y (j = 1, 3).
    std::array<int, 2> fr = F.origin;
    for (int k = 1; j == 1 && k < L; ++k) step(fr, 0);
    for (int k = 1; j == 2 && k < W; ++k) step(fr, 1);
    row.assign(1, fr);
    for (int k = 1; k < n; ++k) {
      step(fr, along);
      row.push_back(fr);
    }
    // The crossed edges are the row's cells in order, up to a rotation (a closed set starts anywhere) and the
    // direction the set runs along the side, each through the cell's outer side; for a shrinking face the crossed
    // edge is the front quad's side facing the back, i.e. also the row cell's outer side.
    int first = 0;
    while (first < n && crossed[first].quad != row[0][0]) ++first;
    if (first == n) continue;
    auto matches = [&](int dir) {
      for (int k = 0; k < n; ++k) {
        const FineEdge& e = crossed[((first + dir * k) % n + n) % n];
        if (e.quad != row[k][0] || e.side != mod4(row[k][1] + kOut[j])) return false;
      }
      return true;
    };
    if (!matches(1) && !matches(-1)) continue;
    std::array<int, 2> origin = F.origin;
    int len = L, wid = W;
    if (grows) {
      // The new row: a grid along the side, regular vertices between it and the old row, no feature between its
      // cells, and no contact with the face beyond it or past its ends.
      next = row;
      for (auto& c : next)
        if (!step(c, kOut[j])) return false;
      for (int k = 0; k < n; ++k) {
        const auto& c = next[k];
        if (label_[c[0]] != f) return false;
        const int beyond = quads_->adjacentQuad(c[0], mod4(c[1] + kOut[j]));
        if (beyond >= 0 && label_[beyond] == f) return false;
        if (k + 1 < n) {
          if (isFeature(*quads_, c[0], mod4(c[1] + along))) return false;
          std::array<int, 2> a = c;
          if (!step(a, along) || a != next[k + 1]) return false;
          // The vertex between row cells k and k + 1 on the outer side becomes interior.
          if (!vertexRegular(frameCorner(row[k], kOut[j], along))) return false;
        }
      }
      const int before = quads_->adjacentQuad(next[0][0], mod4(next[0][1] + along + 2));
      const int after = quads_->adjacentQuad(next[n - 1][0], mod4(next[n - 1][1] + along));
      if ((before >= 0 && label_[before] == f) || (after >= 0 && label_[after] == f)) return false;
      if (j == 0 || j == 3) origin = next[0];
      (along == 0 ? wid : len) += 1;
    } else {
      // A full side row leaves: the rest is a sub-rectangle of a valid one (stepSet checked that it keeps a quad in
      // every column).
      if ((along == 0 ? W : L) < 2) return false;
      if (j == 0) step(origin, 1);
      if (j == 3) step(origin, 0);
      (along == 0 ? wid : len) -= 1;
    }
    // validateRect's orientation: the grid frame of the anchor quad with rotation 0. stepSet leaves the anchor in
    // the new row (a grown face: the last quad relabelled) or in the row behind the one that left (a shrunk face).
    const int anchor = F.anyQuad;
    std::array<int, 2> found{-1, -1};
    for (int k = 0; k < n && found[0] < 0; ++k) {
      std::array<int, 2> c = grows ? next[k] : row[k];
      if (!grows && !step(c, mod4(kOut[j] + 2))) return false;
      if (c[0] == anchor) found = c;
    }
    if (found[0] < 0 || label_[anchor] != f) return false;
    const int delta = mod4(-found[1]);
    std::array<int, 2> corner = origin;
    if (delta == 1 || delta == 2)
      for (int k = 1; k < len; ++k) step(corner, 0);
    if (delta == 2 || delta == 3)
      for (int k = 1; k < wid; ++k) step(corner, 1);
    corner[1] = mod4(corner[1] + delta);
    if (delta % 2 == 1) std::swap(len, wid);
    recordRect(f, corner, len, wid);
    return true;
  }
  return false;
}

// Extents of cell f from the runs of its sectors' frames along their axes (consistent between neighbouring sectors);
// false if they are not.
bool PatchLayout::cellExtents(int f, std::vector<int>& ext) {
  const LayoutFace& F = faces_[f];
  const int k = int(F.sectorFrames.size());
  if (k == 0) return false;
  const int nsep = F.seedOnBoundary ? k + 1 : k;
  auto run = [&](std::array<int, 2> fr, int dir) {
    int n = 1;
    while (true) {
      if (isFeature(*quads_, fr[0], mod4(fr[1] + dir))) break;
      if (!step(fr, dir) || label_[fr[0]] != f) break;
      if (++n > F.size) return -1;
    }
    return n;
  };
  ext.assign(nsep, 0);
  for (int j = 0; j < k; ++j) {
    if (label_[F.sectorFrames[j][0]] != f) return false;
    int rx = run(F.sectorFrames[j], 0), ry = run(F.sectorFrames[j], 1);
    if (rx < 0 || ry < 0) return false;
    if (ext[j] != 0 && ext[j] != rx) return false;
    ext[j] = rx;
    const int jn = (j + 1) % nsep;
    if (ext[jn] != 0 && ext[jn] != ry) return false;
    ext[jn] = ry;
  }
  return true;
}

namespace {
// Quads of a cell with these extents: sector j is ext[j] x ext[j + 1].
int64_t cellArea(const std::vector<int>& ext, int k) {
  int64_t total = 0;
  for (int j = 0; j < k; ++j) total += int64_t(ext[j]) * ext[(j + 1) % int(ext.size())];
  return total;
}

// Sum over sectors of the same-label adjacencies inside them (and across the interior separatrices) that a valid
// cell with these extents has: 2 per shared fine edge.
int expectedCellAdjacencies(const std::vector<int>& ext, int k, bool seedOnBoundary) {
  const int nsep = int(ext.size());
  int expectedAdj = 0;
  for (int j = 0; j < k; ++j) {
    const int a = ext[j], b = ext[(j + 1) % nsep];
    expectedAdj += 2 * (a * (b - 1) + b * (a - 1));
  }
  for (int j = seedOnBoundary ? 1 : 0; j <= k - 1; ++j) expectedAdj += 2 * ext[j];
  return expectedAdj;
}
} // namespace

bool PatchLayout::validateCell(int f) {
  LayoutFace& F = faces_[f];
  const int k = int(F.sectorFrames.size());
  std::vector<int> ext;
  if (!cellExtents(f, ext)) return false;
  const int nsep = int(ext.size());
  if (cellArea(ext, k) != F.size) return false;
  ++stampValue_;
  GridCheck check{*this, *quads_, stamp_, stampValue_};
  std::vector<std::vector<std::array<int, 2>>> grids(k);
  std::vector<std::array<int, 2>> all;
  for (int j = 0; j < k; ++j) {
    if (!check.run(F.sectorFrames[j], ext[j], ext[(j + 1) % nsep], f, grids[j])) return false;
    all.insert(all.end(), grids[j].begin(), grids[j].end());
  }
  // Interior separatrices: sector j's row y = 0 lies across separatrix j from sector j-1's column x = 0.
  const int firstSep = F.seedOnBoundary ? 1 : 0;
  const int lastSep = F.seedOnBoundary ? k - 1 : k - 1;
  for (int j = firstSep; j <= lastSep; ++j) {
    const int jp = (j + k - 1) % k;
    const int a = ext[j];
    const int lenPrev = ext[jp];
    for (int t = 0; t < a; ++t) {
      std::array<int, 2> g = grids[j][t]; // (t, 0) of sector j
      if (!step(g, 3)) return false;
      if (g[0] != grids[jp][size_t(t) * lenPrev][0]) return false; // (0, t) of sector j-1
      if (t > 0 && !vertexRegular(quads_->Q(grids[j][t][0], (grids[j][t][1] + 3) % 4))) return false;
    }
  }
  if (sameLabelAdjacencies(*this, all, f) != expectedCellAdjacencies(ext, k, F.seedOnBoundary)) return false;
  recordCell(f, ext);
  return true;
}

void PatchLayout::recordCell(int face, const std::vector<int>& extent) {
  faces_[face].extent = extent;
  shapeRecordedAt_[face] = labelChanges_[face];
}

bool PatchLayout::validateGrownCell(int f, int js, const std::vector<int>& added) {
  TMESH_REQUIRE(f >= 0 && f < int(faces_.size()), "T-mesh: validateGrownCell(" << f << ") out of range");
  LayoutFace& F = faces_[f];
  const int k = int(F.sectorFrames.size());
  const int nsep = F.seedOnBoundary ? k + 1 : k;
  // The recorded extents must be current but for the added quads, each labelled once.
  if (F.kind != FaceKind::Cell || k == 0 || int(F.extent.size()) != nsep || js < 0 || js >= nsep ||
      shapeRecordedAt_[f] == UINT64_MAX || shapeRecordedAt_[f] + added.size() != labelChanges_[f])
    return validateFace(f);
  for (int q : added)
    if (label_[q] != f) return validateFace(f);
  std::vector<int> ext;
  if (!cellExtents(f, ext)) return false; // the full check starts with the same extents
  const std::vector<int>& old = F.extent;
  for (int j = 0; j < nsep; ++j)
    if (ext[j] != old[j] + (j == js)) return validateFace(f); // not a growth across separatrix js alone
  if (cellArea(ext, k) != F.size) return false;
  // The full grid check on the sectors that did not change passes as before (stepping does not read labels, their
  // quads are still the cell's and distinct, and the added quads were no cell's). The sectors with a new column
  // (x extent js) or row (y extent js) are checked on the last old line and the new one, exactly as GridCheck does
  // there; the new line's quads must be added quads, each met once.
  const int fresh = ++stampValue_, used = ++stampValue_;
  for (int q : added) stamp_[q] = fresh;
  auto takeNew = [&](const std::array<int, 2>& g) {
    if (label_[g[0]] != f || stamp_[g[0]] != fresh) return false;
    stamp_[g[0]] = used;
    return true;
  };
  std::array<int, 2> newX0{-1, -1}, newY0{-1, -1}; // (a_js, 0) of sector js; (0, a_js) of sector js - 1
  for (int j = 0; j < k; ++j) {
    const int len = ext[j], wid = ext[(j + 1) % nsep];
    const bool growX = j == js, growY = (j + 1) % nsep == js;
    if (growX && growY) return validateFace(f); // a one-sector cell: both axes are the same separatrix
    if (growX) {
      std::array<int, 2> g = F.sectorFrames[j];
      for (int x = 1; x < len - 1; ++x)
        if (!step(g, 0)) return false;
      std::array<int, 2> prev{-1, -1}; // new column's cell below
      for (int y = 0; y < wid; ++y) {
        if (y > 0 && !step(g, 1)) return false; // (len - 2, y): the old last column
        std::array<int, 2> n = g;
        if (!step(n, 0) || !takeNew(n)) return false; // (len - 1, y)
        if (isFeature(*quads_, g[0], g[1])) return false;
        if (y + 1 < wid && !vertexRegular(quads_->Q(g[0], (g[1] + 1) % 4))) return false;
        if (y > 0) {
          if (isFeature(*quads_, prev[0], (prev[1] + 1) % 4)) return false;
          std::array<int, 2> up = prev;
          if (!step(up, 1) || up != n) return false;
        } else {
          newX0 = n;
        }
        prev = n;
      }
    }
    if (growY) {
      std::array<int, 2> g = F.sectorFrames[j];
      for (int y = 1; y < wid - 1; ++y)
        if (!step(g, 1)) return false;
      std::array<int, 2> n = g;
      if (!step(n, 1)) return false;
      for (int x = 0; x < len; ++x) {
        if (x > 0 && (!step(g, 0) || !step(n, 0))) return false; // (x, wid - 2) and (x, wid - 1)
        if (!takeNew(n)) return false;
        if (isFeature(*quads_, g[0], (g[1] + 1) % 4)) return false;
        std::array<int, 2> up = g;
        if (!step(up, 1) || up != n) return false;
        if (x + 1 < len && !vertexRegular(quads_->Q(g[0], (g[1] + 1) % 4))) return false;
        if (x + 1 < len && isFeature(*quads_, n[0], n[1])) return false;
        if (x == 0) newY0 = n;
      }
    }
  }
  // The grown separatrix's new position t = a_js - 1, if it is interior.
  const int firstSep = F.seedOnBoundary ? 1 : 0;
  if (js >= firstSep && js <= k - 1) {
    std::array<int, 2> g = newX0;
    if (!step(g, 3) || g[0] != newY0[0]) return false;
    if (ext[js] - 1 > 0 && !vertexRegular(quads_->Q(newX0[0], (newX0[1] + 3) % 4))) return false;
  }
  // Same-label adjacencies: the old cell had exactly its expected count; the added quads add theirs, and each
  // contact with an old quad counts from both sides.
  int64_t adjacencies = expectedCellAdjacencies(old, k, F.seedOnBoundary);
  for (int q : added) {
    if (stamp_[q] != used) return false; // not every added quad is in the grown grid
    for (int s = 0; s < 4; ++s) {
      const int n = quads_->adjacentQuad(q, s);
      if (n >= 0 && label_[n] == f) adjacencies += stamp_[n] == used ? 1 : 2;
    }
  }
  if (adjacencies != expectedCellAdjacencies(ext, k, F.seedOnBoundary)) return false;
  recordCell(f, ext);
  return true;
}

bool PatchLayout::validateAll(std::string* why) {
  for (int q = 0; q < numQuads(); ++q) {
    if (label_[q] < 0 || !faces_[label_[q]].alive) {
      if (why) *why = "quad " + std::to_string(q) + " is not covered";
      return false;
    }
  }
  for (int f = 0; f < int(faces_.size()); ++f) {
    if (!faces_[f].alive || faces_[f].size == 0) continue;
    if (!validateFace(f)) {
      if (why) *why = "face " + std::to_string(f) + " has an invalid shape";
      return false;
    }
  }
  return true;
}

EdgeSet PatchLayout::attachedSet(const FineEdge& e, bool regular) const {
  EdgeSet out;
  if (e.quad < 0 || !isTBoundary(e.quad, e.side)) return out;
  const auto& A = quads_->adjacentQuad;
  const auto& S = quads_->adjacentSide;
  const int guardMax = 4 * numQuads() + 4;
  std::vector<FineEdge> fwd, bwd;
  // Forward: towards corner side+1 of the back quad.
  FineEdge cur = e;
  for (int guard = 0; guard < guardMax; ++guard) {
    const int B = cur.quad, s = cur.side;
    const int w = quads_->Q(B, (s + 1) % 4);
    if (!vertexRegular(w)) break;
    const int Fq = A(B, s), sF = S(B, s);
    const int B2 = A(B, (s + 1) % 4), t = S(B, (s + 1) % 4);
    FineEdge next{B2, (t + 1) % 4};
    if (!isTBoundary(next.quad, next.side)) break;
    if (!regular && isTBoundary(B, (s + 1) % 4) && isTBoundary(Fq, (sF + 3) % 4)) break; // cross
    if (next == e) {
      out.closed = true;
      break;
    }
    fwd.push_back(next);
    cur = next;
  }
  if (!out.closed) {
    cur = e;
    for (int guard = 0; guard < guardMax; ++guard) {
      const int B = cur.quad, s = cur.side;
      const int w = quads_->Q(B, s);
      if (!vertexRegular(w)) break;
      const int Fq = A(B, s), sF = S(B, s);
      const int B2 = A(B, (s + 3) % 4), t = S(B, (s + 3) % 4);
      FineEdge prev{B2, (t + 3) % 4};
      if (!isTBoundary(prev.quad, prev.side)) break;
      if (!regular && isTBoundary(B, (s + 3) % 4) && isTBoundary(Fq, (sF + 1) % 4)) break;
      if (prev == e) {
        out.closed = true;
        break;
      }
      bwd.push_back(prev);
      cur = prev;
    }
  }
  out.edges.assign(bwd.rbegin(), bwd.rend());
  out.edges.push_back(e);
  out.edges.insert(out.edges.end(), fwd.begin(), fwd.end());
  return out;
}

bool PatchLayout::stepSet(EdgeSet& set) {
  const size_t pos = mark();
  const size_t n = set.edges.size();
  std::vector<FineEdge> front(n);
  std::vector<int> backLabel(n), frontLabel(n), beyond(n, -1);
  ++stampValue_;
  for (size_t i = 0; i < n; ++i) {
    const FineEdge& e = set.edges[i];
    if (isFeature(*quads_, e.quad, e.side)) return false;
    front[i] = across(e);
    if (front[i].quad < 0) return false;
    backLabel[i] = label_[e.quad];
    frontLabel[i] = label_[front[i].quad];
    if (backLabel[i] < 0 || backLabel[i] == frontLabel[i]) return false;
    if (stamp_[front[i].quad] == stampValue_) return false;
    stamp_[front[i].quad] = stampValue_;
    if (frontLabel[i] >= 0) {
      // A face in front shrinks: it must keep at least one quad in this column.
      FineEdge ff = across({front[i].quad, (front[i].side + 2) % 4});
      if (ff.quad < 0 || label_[ff.quad] != frontLabel[i]) return false;
      beyond[i] = ff.quad;
    }
  }
  std::vector<int> affected;
  for (size_t i = 0; i < n; ++i) {
    affected.push_back(backLabel[i]);
    if (frontLabel[i] >= 0) affected.push_back(frontLabel[i]);
  }
  std::sort(affected.begin(), affected.end());
  affected.erase(std::unique(affected.begin(), affected.end()), affected.end());
  // Rect faces whose recorded rectangle is current (before the labels change) and that only grow or only shrink in
  // this step are checked on the changed rows alone (stepRect); the others are validated in full.
  std::vector<std::vector<FineEdge>> crossed(affected.size());
  std::vector<int> growth(affected.size(), 0); // +1 grows, -1 shrinks, 2 both, 0 full validation
  for (size_t a = 0; a < affected.size(); ++a)
    if (!rectCurrent(affected[a])) growth[a] = 2;
  for (size_t i = 0; i < n; ++i) {
    for (int side = 0; side < 2; ++side) {
      const int f = side == 0 ? backLabel[i] : frontLabel[i];
      if (f < 0) continue;
      const size_t a = size_t(std::lower_bound(affected.begin(), affected.end(), f) - affected.begin());
      const int g = side == 0 ? 1 : -1;
      if (growth[a] == 2) continue;
      if (growth[a] != 0 && growth[a] != g) {
        growth[a] = 2;
        continue;
      }
      growth[a] = g;
      crossed[a].push_back(side == 0 ? set.edges[i] : front[i]);
    }
  }
  for (size_t i = 0; i < n; ++i) setLabel(front[i].quad, backLabel[i]);
  for (size_t i = 0; i < n; ++i)
    if (frontLabel[i] >= 0 && label_[beyond[i]] == frontLabel[i]) faces_[frontLabel[i]].anyQuad = beyond[i];
  for (size_t a = 0; a < affected.size(); ++a) {
    const int f = affected[a];
    if ((growth[a] == 1 || growth[a] == -1) && stepRect(f, crossed[a], growth[a] > 0)) continue;
    if (!validateFace(f)) {
      rollback(pos);
      return false;
    }
  }
  for (size_t i = 0; i < n; ++i)
    set.edges[i] = {front[i].quad, (front[i].side + 2) % 4};
  return true;
}

int PatchLayout::maxMoveDistance(const EdgeSet& set, int cap) {
  if (set.edges.empty()) return 0;
  const size_t pos = mark();
  EdgeSet copy = set;
  int d = 0;
  while (d < cap && stepSet(copy))
    ++d;
  rollback(pos);
  return d;
}

bool PatchLayout::moveEdgeSet(EdgeSet& set, int d) {
  if (d == 0) return true;
  if (set.edges.empty()) return false;
  const size_t pos = mark();
  EdgeSet copy = set;
  for (int i = 0; i < d; ++i) {
    if (!stepSet(copy)) {
      rollback(pos);
      return false;
    }
  }
  set = copy;
  return true;
}

int PatchLayout::tDegree(int v) const {
  int deg = 0;
  for (int qc : vertexQuads_[v]) {
    const int q = qc / 4, c = qc % 4;
    if (isTBoundary(q, c)) ++deg;
    if (quads_->adjacentQuad(q, (c + 3) % 4) < 0) ++deg; // a boundary side ending at v is seen from one quad only
  }
  return deg;
}

bool PatchLayout::isTVertex(int v) const {
  const int n = int(vertexQuads_[v].size());
  if (n == 0) return false;
  const int deg = tDegree(v);
  if (onBoundary_[v]) return n != 2 || deg != 2;
  if (n != 4) return true;
  if (deg == 0) return false;
  if (deg != 2) return true;
  for (int qc : vertexQuads_[v]) {
    const int q = qc / 4, c = qc % 4;
    if (isTBoundary(q, c) && isTBoundary(q, (c + 3) % 4)) return true; // the two edges turn here
  }
  return false;
}

bool PatchLayout::isTJoint(int v) const {
  return vertexRegular(v) && tDegree(v) == 3;
}

int PatchLayout::countTJoints() const {
  int n = 0;
  for (int v = 0; v < int(vertexQuads_.size()); ++v)
    if (isTJoint(v)) ++n;
  return n;
}

int PatchLayout::tJointChangeSince(size_t pos) {
  std::vector<int> verts;
  std::vector<std::pair<int, int>> current; // (quad, label now), one entry per relabelled quad
  ++stampValue_;
  for (size_t i = pos; i < undo_.size(); ++i) {
    const int q = undo_[i].first;
    if (stamp_[q] == stampValue_) continue;
    stamp_[q] = stampValue_;
    current.push_back({q, label_[q]});
    for (int c = 0; c < 4; ++c) verts.push_back(quads_->Q(q, c));
  }
  std::sort(verts.begin(), verts.end());
  verts.erase(std::unique(verts.begin(), verts.end()), verts.end());
  auto count = [&]() {
    int n = 0;
    for (int v : verts)
      if (isTJoint(v)) ++n;
    return n;
  };
  const int after = count();
  for (size_t i = undo_.size(); i-- > pos;) label_[undo_[i].first] = undo_[i].second; // ends at the oldest entry
  const int before = count();
  for (auto [q, l] : current) label_[q] = l;
  return after - before;
}

} // namespace tmesh
