// T-mesh optimization (Myles et al. 2010, Section 5.3): extension, growing a patch across one of its sides by d
// rows into the patches in front, which shrink, vanish or split where they stick out sideways. The strip in front,
// the faces it cuts, the trial of one d, the choice of the best d and the grown face's validity on the strip alone.
#include "optimization/optimizer.h"

namespace tmesh::opt {

std::vector<std::vector<std::array<int, 2>>> Optimizer::frontRows(int f, int j, int rows) {
  std::vector<std::vector<std::array<int, 2>>> strip;
  std::vector<std::array<int, 2>> cur = sideFrames(f, j);
  if (cur.empty()) return strip;
  const int dir = kOutDir[j];
  const auto& label = L_.label();
  std::vector<int> first(cur.size(), -1);
  ++stripValue_;
  for (int k = 0; k < rows; ++k) {
    std::vector<std::array<int, 2>> next = cur;
    bool ok = true;
    for (size_t i = 0; i < next.size() && ok; ++i) {
      auto& fr = next[i];
      const int exit = mod4(fr[1] + dir);
      if (qm_.sideIsFeature.size() && qm_.sideIsFeature(fr[0], exit)) ok = false;
      else if (!L_.step(fr, dir)) ok = false;
      else {
        const int q = fr[0], lab = label[q];
        if (lab < 0 || lab == f || stripStamp_[q] == stripValue_) ok = false;
        else if (k == 0) first[i] = lab;
        else if (lab != first[i]) ok = false;
        if (ok) stripStamp_[q] = stripValue_, stripRow_[q] = k;
      }
    }
    if (!ok) break;
    strip.push_back(next);
    cur = std::move(next);
  }
  return strip;
}

const Optimizer::Grid& Optimizer::gridOf(int g) {
  if (int(grids_.size()) <= g) grids_.resize(g + 1);
  Grid& c = grids_[g];
  const Rect& r = rects_[g];
  if (c.build != 0 && c.rect.origin == r.origin && c.rect.length == r.length && c.rect.width == r.width) return c;
  c.rect = r;
  c.build = ++gridBuilds_;
  c.cells.resize(size_t(r.length) * r.width);
  std::array<int, 2> rowStart = r.origin;
  for (int y = 0; y < r.width; ++y) {
    if (y > 0) L_.step(rowStart, 1);
    std::array<int, 2> cur = rowStart;
    for (int xx = 0; xx < r.length; ++xx) {
      if (xx > 0) L_.step(cur, 0);
      c.cells[size_t(y) * r.length + xx] = cur;
      posX_[cur[0]] = xx;
      posY_[cur[0]] = y;
      posC_[cur[0]] = cur[1];
      posBuild_[cur[0]] = c.build;
    }
  }
  return c;
}

bool Optimizer::frontOf(int g, Front& fr) {
  const LayoutFace& F = L_.faces()[g];
  if (F.kind != FaceKind::Rect || F.anyQuad < 0 || L_.label()[F.anyQuad] != g) return false;
  const Grid& grid = gridOf(g);
  const int a = F.anyQuad;
  if (posBuild_[a] != grid.build) return false;
  fr.face = g;
  fr.grid = grid.cells.data();
  fr.Lc = grid.rect.length;
  fr.Wc = grid.rect.width;
  fr.turn = mod4(-posC_[a]); // the anchor's frame {a, 0} is its committed frame turned by -posC_[a]
  fr.Lx = fr.turn % 2 ? fr.Wc : fr.Lc;
  fr.Wy = fr.turn % 2 ? fr.Lc : fr.Wc;
  L_.setRect(g, fr.cell(0, 0), fr.Lx, fr.Wy);
  return true;
}

bool Optimizer::prepareExtension(int f, int j, int maxRows, Extension& x) {
  x.face = f;
  x.side = j;
  x.strip = frontRows(f, j, maxRows);
  x.stamp = stripValue_;
  if (x.strip.empty()) return false;
  const int dir = kOutDir[j];
  std::vector<int> G;
  for (const auto& fr : x.strip[0]) G.push_back(L_.label()[fr[0]]);
  std::sort(G.begin(), G.end());
  G.erase(std::unique(G.begin(), G.end()), G.end());
  for (int g : G) {
    Front fr;
    if (!frontOf(g, fr)) return false;
    x.fronts.push_back(fr);
  }
  x.where.resize(x.strip.size());
  for (size_t k = 0; k < x.strip.size(); ++k) {
    for (const auto& c : x.strip[k]) {
      const int q = c[0];
      // frontRows gives every row's quad i the label of row 0's, one of G.
      const int id = int(std::lower_bound(G.begin(), G.end(), L_.label()[q]) - G.begin());
      if (id == int(G.size()) || G[id] != L_.label()[q] || posBuild_[q] != grids_[G[id]].build) return false;
      const Front& fr = x.fronts[id];
      const auto p = fr.fromCommitted(posX_[q], posY_[q]);
      x.where[k].push_back({id, p[0], p[1]});
      if (k == 0) {
        // Direction of growth in g's grid: the side of q the strip continues through, relative to g's +x side.
        const int gdir = mod4(mod4(c[1] + dir) - mod4(posC_[q] + fr.turn));
        x.fronts[id].alongY = gdir == 1 || gdir == 3;
      }
    }
  }
  return true;
}

std::array<std::array<int, 4>, 4> Optimizer::piecesOf(const Front& fr, const Box& b) {
  if (fr.alongY)
    return {{{0, fr.Lx, 0, b.y0}, {0, fr.Lx, b.y1, fr.Wy}, {0, b.x0, b.y0, b.y1}, {b.x1, fr.Lx, b.y0, b.y1}}};
  return {{{0, b.x0, 0, fr.Wy}, {b.x1, fr.Lx, 0, fr.Wy}, {b.x0, b.x1, 0, b.y0}, {b.x0, b.x1, b.y1, fr.Wy}}};
}

double Optimizer::extend(const Extension& x, int d, bool build) {
  if (d < 1 || d > int(x.strip.size())) return kInf;
  const int f = x.face;
  std::vector<Box> box(x.fronts.size());
  for (int k = 0; k < d; ++k)
    for (const StripCell& c : x.where[k]) box[c.front].add(c);
  for (const Box& b : box)
    if (!b.rectangular()) return kInf; // the strip's part is not a rectangle
  if (!build) {
    TMESH_CHECK(opt_.maxError <= 0, "T-mesh optimization: an unbuilt extension trial needs the energy of sizes");
    // end() puts back the committed rectangles of these faces, as after a built trial (frontOf recorded the faces
    // in front in their anchors' frames; later steps read the committed frames).
    dirty_.push_back(f);
    for (const Front& fr : x.fronts) dirty_.push_back(fr.face);
    Rect grown;
    if (!grownFaceValid(x, d, grown)) return kInf;
    const Rect& F = grown;
    double delta = sizeEnergy(F.length, F.width) - committed(f);
    for (size_t id = 0; id < x.fronts.size(); ++id) {
      const Front& fr = x.fronts[id];
      bool kept = false;
      for (const auto& p : piecesOf(fr, box[id])) {
        if (p[1] <= p[0] || p[3] <= p[2]) continue;
        delta += sizeEnergy(p[1] - p[0], p[3] - p[2]) - (kept ? 0.0 : committed(fr.face));
        kept = true;
      }
      if (!kept) delta += 0.0 - committed(fr.face); // g is used up
    }
    return delta;
  }
  for (int k = 0; k < d; ++k)
    for (const auto& c : x.strip[k]) L_.setLabel(c[0], f);
  dirty_.push_back(f);
  for (const Front& fr : x.fronts) dirty_.push_back(fr.face);
  std::vector<int> changed{f};
  std::vector<std::pair<int, Rect>> rects;
  for (size_t id = 0; id < x.fronts.size(); ++id) {
    const Front& fr = x.fronts[id];
    const Box& b = box[id];
    changed.push_back(fr.face);
    bool kept = false;
    for (const auto& p : piecesOf(fr, b)) {
      if (p[1] <= p[0] || p[3] <= p[2]) continue;
      std::vector<int> quads;
      for (int y = p[2]; y < p[3]; ++y)
        for (int xx = p[0]; xx < p[1]; ++xx) quads.push_back(fr.cell(xx, y)[0]);
      const auto origin = fr.cell(p[0], p[2]);
      int face = fr.face;
      if (!kept) {
        L_.setAnchor(fr.face, quads.front()); // the first piece keeps g's label
        kept = true;
      } else {
        face = L_.addFace(LayoutFace{}, quads);
        changed.push_back(face);
      }
      rects.push_back({face, {origin, p[1] - p[0], p[3] - p[2]}});
    }
  }
  for (const auto& [face, r] : rects) L_.setRect(face, r.origin, r.length, r.width); // sub-rectangles of valid ones
  L_.setAnchor(f, x.strip[d - 1].front()[0]);
  Rect grown;
  if (!grownFaceValid(x, d, grown)) return kInf; // singular vertices, features or self-contact in the strip
  L_.setRect(f, grown.origin, grown.length, grown.width); // end() restores the committed one if the trial is dropped
  return updateTrial(changed, false);
}

std::pair<int, double> Optimizer::bestExtension(const Extension& x) {
  const int rows = int(x.strip.size());
  int bestD = 0;
  double bestDelta = kInf;
  auto tryRows = [&](int d) {
    const Trial t = begin();
    const double delta = extend(x, d, opt_.maxError > 0);
    end(t);
    if (delta < bestDelta || (delta == bestDelta && d < bestD)) bestDelta = delta, bestD = d;
  };
  if (opt_.maxError > 0) {
    for (int d = 1; d <= rows; ++d) tryRows(d);
    return {bestD, bestDelta};
  }
  std::vector<Box> box(x.fronts.size());
  const LayoutFace F = L_.faces()[x.face];
  const bool alongSide = x.side == 0 || x.side == 2; // the strip adds to the width
  std::vector<std::pair<double, int>> predicted;
  for (int d = 1; d <= rows; ++d) {
    for (const StripCell& c : x.where[d - 1]) box[c.front].add(c);
    double delta = sizeEnergy(F.length + (alongSide ? 0 : d), F.width + (alongSide ? d : 0)) - committed(x.face);
    bool rectangular = true;
    for (size_t id = 0; id < x.fronts.size() && rectangular; ++id) {
      rectangular = box[id].rectangular();
      delta -= committed(x.fronts[id].face);
      for (const auto& p : piecesOf(x.fronts[id], box[id]))
        if (p[1] > p[0] && p[3] > p[2]) delta += sizeEnergy(p[1] - p[0], p[3] - p[2]);
    }
    if (rectangular) predicted.push_back({delta, d});
  }
  std::sort(predicted.begin(), predicted.end());
  for (const auto& [prediction, d] : predicted) {
    if (std::isfinite(bestDelta) && prediction > bestDelta + 1e-9 * std::max(1.0, std::abs(bestDelta))) break;
    tryRows(d);
  }
  return {bestD, bestDelta};
}

bool Optimizer::grownFaceValid(const Extension& x, int d, Rect& grown) {
  TMESH_CHECK(x.stamp == stripValue_, "T-mesh optimization: the strip's row marks were overwritten");
  const int f = x.face, j = x.side;
  const LayoutFace& F = L_.faces()[f];
  const int dir = kOutDir[j], along = (j == 0 || j == 2) ? 0 : 1;
  if (x.sideRow.empty()) x.sideRow = sideFrames(f, j);
  const std::vector<std::array<int, 2>>& side = x.sideRow;
  const int n = int(side.size());
  auto cell = [&](int k, int i) -> const std::array<int, 2>& { return k < 0 ? side[i] : x.strip[k][i]; };
  // Row k's label-free checks (k = -1: f's own side row).
  while (int(x.rowOk.size()) < d + 1) {
    const int k = int(x.rowOk.size()) - 1;
    bool ok = true, regular = true;
    for (int i = 0; i + 1 < n; ++i) {
      if (k >= 0 && ok) {
        std::array<int, 2> next = cell(k, i);
        if ((qm_.sideIsFeature.size() && qm_.sideIsFeature(next[0], mod4(next[1] + along)) != 0) ||
            !L_.step(next, along) || next != cell(k, i + 1))
          ok = false;
      }
      if (regular && !L_.vertexRegular(L_.frameCorner(cell(k, i), dir, along))) regular = false;
    }
    x.rowOk.push_back(ok);
    x.farRegular.push_back(regular);
  }
  for (int k = -1; k < d; ++k) {
    if (!x.rowOk[size_t(k + 1)]) return false;
    if (k < d - 1 && !x.farRegular[size_t(k + 1)]) return false;
  }
  // Self-contact across the new boundary, with the labels the grown face would have.
  const auto& label = L_.label();
  auto beyondIsF = [&](const std::array<int, 2>& fr, int g) {
    const int q = qm_.adjacentQuad(fr[0], mod4(fr[1] + g));
    if (q < 0) return false;
    return label[q] == f || (stripStamp_[q] == x.stamp && stripRow_[q] < d);
  };
  for (int i = 0; i < n; ++i)
    if (beyondIsF(x.strip[d - 1][i], dir)) return false;
  for (int k = 0; k < d; ++k)
    if (beyondIsF(x.strip[k][0], mod4(along + 2)) || beyondIsF(x.strip[k][n - 1], along)) return false;
  const bool grows = j == 1 || j == 2; // growing towards +x / +y keeps the origin
  grown = {grows ? F.origin : x.strip[d - 1][0], F.length + (along == 1 ? d : 0), F.width + (along == 0 ? d : 0)};
  LayoutFace G = F;
  G.origin = grown.origin, G.length = grown.length, G.width = grown.width;
  return L_.rectCornersDistinct(G);
}

} // namespace tmesh::opt
