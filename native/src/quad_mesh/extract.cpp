// Quad extraction, steps (3) to (6): the traces of the slots, the faces they bound, the quads with their charts, the
// triangles' quads and the quad vertices; run() calls every step in order.
#include "detail/trace.h"
#include "quad_mesh/extractor.h"

#include <algorithm>
#include <array>
#include <sstream>

namespace tmesh::qex {

/// Diagnostic text for a face walk: grid points (owner, 3D position) and the slots taken.
std::string Extractor::describeWalk(const std::vector<int>& path) const {
  std::ostringstream os;
  const char* kinds[] = {"triangle", "edge", "vertex"};
  for (int h : path) {
    const GridVertex& g = grid_[slotOwner_[h]];
    const Loc& L = g.loc;
    int owner = L.cls == 0 ? L.f : L.cls == 1 ? edgeOf_[3 * L.f + L.idx] : mesh_.F(L.f, L.idx);
    Eigen::RowVector3d x = Eigen::RowVector3d::Zero();
    double area = double(orient(corner(L.f, 0), corner(L.f, 1), corner(L.f, 2)));
    for (int k = 0; k < 3; ++k)
      x += double(orient(corner(L.f, k + 1), corner(L.f, k + 2), L.p)) / area * mesh_.V.row(mesh_.F(L.f, k));
    os << "[grid point " << slotOwner_[h] << " on " << kinds[L.cls] << " " << owner << " at (" << x << "), uv ("
       << double(L.p.x) / kUnit << ", " << double(L.p.y) / kUnit << ") of triangle " << L.f << ", slot "
       << h - g.slotBegin << "/" << g.slotCount << " towards " << axisIndex(slots_[h].dir) << " in triangle "
       << slots_[h].start.f << "] ";
  }
  return os.str();
}

QuadMesh Extractor::run() {
  buildTopology();
  quantize();
  reportProgress(progress_, "quad extraction", 0.02);
  findGridPoints();
  findSlots();
  traceHalfEdges();
  checkTwins();
  reportProgress(progress_, "quad extraction", 0.6);
  walkFaces();
  findCellCentres();
  groupCentres();
  numberQuads();
  QuadMesh qm;
  fillQuads(qm);
  if (maskedTriangles_ > 0) findDoubledSides(qm);
  coverTriangles(qm);
  fillVertices(qm);
  qm.danglingIsoLines = dangling_;
  qm.droppedCells = dropped_;
  qm.filledCells = filledWalks_;
  qm.filledHoles = filledHoles_;
  qm.collapsedCells = collapsed_;
  qm.defectVertices = 0;
  for (int v = 0; v < nV_; ++v)
    if (!regular_[v] && !maskedVertex_[size_t(v)] && canonCorner_[v] >= 0 && !isGridPoint(c_[canonCorner_[v]]))
      ++qm.defectVertices;
  qm.maskedTriangles = maskedTriangles_;
  if (doubledSides_ == 0) computeQuadTopology(qm);
  reportProgress(progress_, "quad extraction", 1.0);
  return qm;
}

/// Quad sides (grid point pairs, before fillVertices) used twice in the same direction: counted, and both ends of
/// each added to openHolePoints_, so that growHoles takes the quads beside them out as well.
void Extractor::findDoubledSides(const QuadMesh& qm) {
  std::vector<std::pair<int, int>> sides;
  sides.reserve(4 * size_t(qm.Q.rows()));
  for (int q = 0; q < int(qm.Q.rows()); ++q)
    for (int k = 0; k < 4; ++k) sides.emplace_back(qm.Q(q, k), qm.Q(q, (k + 1) % 4));
  std::sort(sides.begin(), sides.end());
  for (size_t i = 1; i < sides.size(); ++i) {
    if (sides[i] != sides[i - 1]) continue;
    ++doubledSides_;
    for (int g : {sides[i].first, sides[i].second})
      if (g < int(grid_.size())) openHolePoints_.push_back(g);
  }
}

void Extractor::findSlots() {
  slots_.reserve(4 * grid_.size() + 16);
  sectorValid_.reserve(4 * grid_.size() + 16);
  slotOwner_.reserve(4 * grid_.size() + 16);
  for (int g = 0; g < int(grid_.size()); ++g) addSlots(g);
}

// Trace every half-edge (each edge twice: the two traces must agree).
void Extractor::traceHalfEdges() {
  const int nh = int(slots_.size());
  heDest_.assign(nh, -1);
  heTwin_.assign(nh, -1);
  heFeature_.assign(nh, 0);
  heBoundary_.assign(nh, 0);
  crossedBegin_.assign(nh + 1, 0);
  crossed_.reserve(size_t(nh) * 3);
  for (int h = 0; h < nh; ++h) {
    if (h % 4096 == 0) reportProgress(progress_, "quad extraction", 0.1 + 0.5 * h / std::max(nh, 1));
    TraceOut out;
    size_t before = crossed_.size();
    if (trace(slots_[h].start, out, &crossed_) && (excluded_.empty() || !isExcluded(keyOf(out.end)))) {
      const int b = gridPointAt(out.end);
      TMESH_CHECK(b >= 0, "iso-line from grid point " << slotOwner_[h] << " ends at a point that is not a grid point");
      Walk back;
      TMESH_CHECK(canonicalStart(out.end, -out.dir, true, back), "iso-line cannot be reversed");
      P2 backDir = back.Y - back.X;
      const GridVertex& gb = grid_[b];
      for (int s = gb.slotBegin; s < gb.slotBegin + gb.slotCount; ++s)
        if (slots_[s].start.f == back.f && slots_[s].dir == backDir) heTwin_[h] = s;
      TMESH_CHECK(heTwin_[h] >= 0, "iso-line arrives at grid point " << b << " in no outgoing direction");
      heDest_[h] = b;
      heFeature_[h] = out.feature;
      heBoundary_[h] = out.boundary;
    } else {
      crossed_.resize(before);
      ++dangling_;
    }
    crossedBegin_[h + 1] = int(crossed_.size());
  }
}

void Extractor::checkTwins() const {
  const int nh = int(slots_.size());
  for (int h = 0; h < nh; ++h) {
    if (heDest_[h] < 0) continue;
    int t = heTwin_[h];
    TMESH_CHECK(heTwin_[t] == h && heDest_[t] == slotOwner_[h],
                "iso-line traces disagree between grid points " << slotOwner_[h] << " and " << heDest_[h]);
  }
}

/// The half-edge after h on the face left of h (-1 if the sector between is not a quad corner; why: its kind).
int Extractor::nextInFace(int h, int& why) const {
  int t = heTwin_[h];
  const GridVertex& gb = grid_[heDest_[h]];
  int local = t - gb.slotBegin;
  int sn = gb.slotBegin + (local + gb.slotCount - 1) % gb.slotCount;
  why = sectorValid_[sn];
  return why == kSectorQuad ? sn : -1;
}

// Faces: the face left of h continues at the twin's clockwise neighbour. A walk stops at an exterior sector (the
// face left of it is outside the surface), at a dangling iso-line or a degenerate sector (a cell cut by the
// boundary or touching a parametrization defect), or closes; 4-cycles are quads, longer even cycles are filled with
// quads (fillWalk). At a cone of 90 degrees (one slot) the walk goes on out along the iso-line it came in on; such a
// spike is cut off the closed walk before it is judged (fillTipWalk).
void Extractor::walkFaces() {
  const int nh = int(slots_.size());
  heFace_.assign(nh, -2);
  std::vector<int> path;
  constexpr size_t kMaxWalk = 64;
  for (int h0 = 0; h0 < nh; ++h0) {
    if (heFace_[h0] != -2 || heDest_[h0] < 0) continue;
    path.assign(1, h0);
    heFace_[h0] = -3;
    bool closed = false, counted = true, atTip = false;
    const char* stop = "long";
    for (int h = h0;;) {
      int why = 0;
      int hn = nextInFace(h, why);
      if (hn < 0 && why == kSectorDegenerate && grid_[heDest_[h]].slotCount == 1) {
        hn = grid_[heDest_[h]].slotBegin; // the only iso-line of a cone of 90 degrees: back out along it
        atTip = true;
      }
      if (hn < 0) {
        counted = why != kSectorExterior;
        stop = "degenerate sector";
        break;
      }
      if (heDest_[hn] < 0) {
        stop = "dangling iso-line";
        break;
      }
      if (heFace_[hn] == -1) { // joins a walk that was counted already
        counted = false;
        break;
      }
      if (hn == h0) {
        closed = true;
        break;
      }
      TMESH_CHECK(heFace_[hn] == -2, "face walk from grid point " << slotOwner_[h0] << " runs into another face: "
                                                                   << describeWalk(path));
      if (path.size() >= kMaxWalk) break;
      path.push_back(hn);
      heFace_[hn] = -3;
      h = hn;
    }
    // (Next to triangles left out of the grid a closed walk of 4 can visit a grid point twice: no quad, a hole.)
    if (closed && !atTip && path.size() == 4 && (maskedTriangles_ == 0 || distinctCorners(path))) {
      for (int i = 0; i < 4; ++i) heFace_[path[i]] = int(faces_.size());
      faces_.push_back({path[0], path[1], path[2], path[3]});
    } else {
      if (counted && !(closed && (atTip ? fillTipWalk(path) : fillWalk(path)))) {
        ++dropped_;
        droppedWalks_.push_back(path);
        TMESH_TRACE("quad extraction: walk of " << path.size() << " dropped at (" << gridPosition(slotOwner_[h0]).transpose()
                                                << "): " << (closed ? "closed, not filled" : stop));
      }
      for (int h : path) heFace_[h] = -1;
    }
  }
  for (int h = 0; h < nh; ++h) TMESH_CHECK(heFace_[h] != -3, "face walk left a half-edge marked");
}

bool Extractor::distinctCorners(const std::vector<int>& path) const {
  for (size_t i = 0; i < path.size(); ++i)
    for (size_t j = i + 1; j < path.size(); ++j)
      if (slotOwner_[path[i]] == slotOwner_[path[j]]) return false;
  return true;
}

void Extractor::findCellCentres() {
  info_.resize(faces_.size());
  centres_.reserve(faces_.size());
  for (size_t q = 0; q < faces_.size(); ++q) {
    if (q % 4096 == 0) reportProgress(progress_, "quad extraction", 0.6 + 0.25 * double(q) / double(faces_.size()));
    const Slot& s0 = slots_[faces_[q][0]];
    P2 diag{(s0.dir.x + rot(s0.dir, 1).x) / 2, (s0.dir.y + rot(s0.dir, 1).y) / 2};
    Walk w;
    TraceOut out;
    // Fails only next to parametrization defects (the diagonal meets a vertex of non-360-degree angle).
    if (!canonicalStart(s0.at, diag, true, w) || !trace(w, out, nullptr)) continue;
    P2 C = out.end.p;
    TMESH_CHECK((C.x - kHalf) % kUnit == 0 && (C.y - kHalf) % kUnit == 0, "quad " << q << ": centre off the grid");
    int r = axisIndex(out.acc.dir(s0.dir));
    TMESH_CHECK(r >= 0, "quad " << q << ": side direction not on an axis");
    if (out.end.cls == 2 && !regular_[mesh_.F(out.end.f, out.end.idx)]) continue;
    centres_.push_back({keyOf(out.end), int(q), inverse(toKeyChart(out.end))});
    info_[q] = QuadInfo{out.end.f, int(floorDiv(C.x, kUnit)), int(floorDiv(C.y, kUnit)), r, true};
  }
}

void Extractor::groupCentres() {
  centreBegin_.assign(size_t(nF_ + nV_) + 1, 0);
  centreAt_.resize(centres_.size());
  for (const Centre& c : centres_) ++centreBegin_[ownerOf(c.key) + 1];
  for (int o = 0; o < nF_ + nV_; ++o) centreBegin_[o + 1] += centreBegin_[o];
  {
    std::vector<int> fill(centreBegin_.begin(), centreBegin_.end() - 1);
    for (size_t i = 0; i < centres_.size(); ++i) centreAt_[fill[ownerOf(centres_[i].key)]++] = int(i);
  }
}

// The first centre with key k (each bucket is in cell order).
const Centre* Extractor::centreOf(const Key& k) const {
  const int o = ownerOf(k);
  for (int j = centreBegin_[o]; j < centreBegin_[o + 1]; ++j)
    if (centres_[centreAt_[j]].key == k) return &centres_[centreAt_[j]];
  return nullptr;
}

void Extractor::numberQuads() {
  // Two cells with one centre (only around a defect): the first keeps it, the later one is dropped.
  for (const Centre& c : centres_)
    if (centreOf(c.key) != &c) info_[c.q].keep = false;
  dropConflictingFills();
  quadIndex_.assign(faces_.size(), -1);
  for (size_t q = 0; q < faces_.size(); ++q) {
    if (info_[q].keep) quadIndex_[q] = nq_++;
    else ++dropped_;
  }
  closeOverTips();
  fillHoles();
  const int nh = int(slots_.size());
  for (int h = 0; h < nh; ++h)
    if (heFace_[h] >= 0) heFace_[h] = quadIndex_[heFace_[h]];
  for (Centre& c : centres_) c.q = quadIndex_[c.q];
}

void Extractor::fillQuads(QuadMesh& qm) const {
  const int nAll = nq_ + int(filled_.size());
  qm.Q.resize(nAll, 4);
  qm.quadFace.resize(nAll);
  qm.quadCell.resize(nAll, 2);
  qm.sideIsFeature.resize(nAll, 4);
  qm.isFilledQuad.assign(size_t(nAll), 0);
  for (size_t fq = 0; fq < faces_.size(); ++fq) {
    int q = quadIndex_[fq];
    if (q < 0) continue;
    const QuadInfo& qi = info_[fq];
    qm.quadFace[q] = qi.face;
    qm.quadCell(q, 0) = qi.cellI;
    qm.quadCell(q, 1) = qi.cellJ;
    for (int m = 0; m < 4; ++m) {
      int h = faces_[fq][m];
      qm.Q(q, (qi.r + m) % 4) = slotOwner_[h];
      qm.sideIsFeature(q, (qi.r + m) % 4) = heFeature_[h];
    }
  }
  // Filled quads: no cell; quadFace is the triangle of corner 0 (its cell (0, 0) means nothing).
  for (size_t i = 0; i < filled_.size(); ++i) {
    const int q = nq_ + int(i);
    qm.isFilledQuad[size_t(q)] = 1;
    qm.quadFace[q] = cornerBarycentric(filled_[i].g[0]).first;
    qm.quadCell.row(q).setZero();
    for (int k = 0; k < 4; ++k) {
      qm.Q(q, k) = filled_[i].g[k];
      qm.sideIsFeature(q, k) = filled_[i].feature[k];
    }
  }
}

// Triangles: the quad holding the centroid, the triangle's corners in its frame, the quads overlapping it.
void Extractor::coverTriangles(QuadMesh& qm) const {
  qm.triangleQuads.assign(nF_, {});
  qm.triangleQuad = Eigen::VectorXi::Constant(nF_, -1);
  qm.triangleCornerInQuad = RowMatrixXd::Zero(3 * nF_, 2);
  std::vector<Xf> toQuad(static_cast<size_t>(nF_)); // per triangle with a quad: its chart -> the chart of the quad's cell
  std::vector<char> inOwnCell(static_cast<size_t>(nF_), 0); // the cell around its centroid is a quad
  const auto place = [&](int f, int q) {
    qm.triangleQuad[f] = q;
    for (int k = 0; k < 3; ++k) {
      P2 p = toQuad[size_t(f)](corner(f, k));
      qm.triangleCornerInQuad(3 * f + k, 0) = double(p.x - i64(qm.quadCell(q, 0)) * kUnit) / double(kUnit);
      qm.triangleCornerInQuad(3 * f + k, 1) = double(p.y - i64(qm.quadCell(q, 1)) * kUnit) / double(kUnit);
    }
    qm.triangleQuads[f].push_back(q);
  };
  for (int f = 0; f < nF_; ++f) {
    if (f % 4096 == 0) reportProgress(progress_, "quad extraction", 0.85 + 0.1 * f / nF_);
    P2 sum = corner(f, 0) + corner(f, 1) + corner(f, 2);
    TMESH_CHECK(sum.x % 3 == 0 && sum.y % 3 == 0, "centroid not exact");
    const P2 cen{sum.x / 3, sum.y / 3};
    const P2 cell{floorDiv(cen.x, kUnit), floorDiv(cen.y, kUnit)};
    // The quad of the cell around the centroid; where that cell is no quad (a hole, or its centre lies past a
    // boundary or a branch point the trace cannot pass), the nearest of the cells around it that is one.
    TraceOut out;
    const auto quadCentre = [&](int di, int dj) -> const Centre* {
      const P2 target{(cell.x + di) * kUnit + kHalf, (cell.y + dj) * kUnit + kHalf};
      if (cen == target) {
        out = TraceOut();
        out.end = classify(f, cen);
      } else {
        Walk w;
        w.f = f, w.mode = 0, w.X = cen, w.Y = target;
        if (!trace(w, out, nullptr)) return nullptr;
      }
      const Centre* c = centreOf(keyOf(out.end));
      return c && c->q >= 0 ? c : nullptr;
    };
    if (masked_[size_t(f)]) continue; // no cell of its own (markDefects): a neighbour's quad, then a filled one
    const Centre* centre = quadCentre(0, 0);
    inOwnCell[size_t(f)] = centre != nullptr;
    if (!centre) {
      std::array<std::pair<i64, int>, 8> around; // (squared distance of the cell centre, 3 (dj + 1) + di + 1)
      for (int k = 0, n = 0; k < 9; ++k) {
        if (k == 4) continue;
        const i64 dx = (cell.x + k % 3 - 1) * kUnit + kHalf - cen.x, dy = (cell.y + k / 3 - 1) * kUnit + kHalf - cen.y;
        around[size_t(n++)] = {dx * dx + dy * dy, k};
      }
      std::sort(around.begin(), around.end());
      for (const auto& [d2, k] : around)
        if ((centre = quadCentre(k % 3 - 1, k / 3 - 1))) break;
    }
    if (!centre) continue;
    toQuad[size_t(f)] = compose(centre->xf, compose(toKeyChart(out.end), out.acc));
    place(f, centre->q);
  }
  // Triangles with no quad in the cells around their own (deep in a hole that fillHoles closed, or next to a boundary
  // off the grid): the quad of a neighbour across an edge, in that neighbour's frame carried across the edge.
  std::vector<int> front;
  for (int f = 0; f < nF_; ++f)
    if (qm.triangleQuad[f] >= 0) front.push_back(f);
  for (size_t i = 0; i < front.size(); ++i) {
    const int g = front[i];
    for (int k = 0; k < 3; ++k) {
      const int f = nbr_[3 * g + k];
      if (f < 0 || qm.triangleQuad[f] >= 0) continue;
      toQuad[size_t(f)] = compose(toQuad[size_t(g)], xf_[3 * f + nbrLocal_[3 * g + k]]);
      place(f, qm.triangleQuad[g]);
      if (masked_[size_t(f)]) unfoldCorners(qm, f, nbrLocal_[3 * g + k]); // its uv is flipped: from g's corners
      front.push_back(f);
    }
  }
  moveIntoFilledQuads(qm, inOwnCell);
  const int nh = int(slots_.size());
  for (int h = 0; h < nh; ++h) {
    if (heFace_[h] < 0) continue;
    for (int i = crossedBegin_[h]; i < crossedBegin_[h + 1]; ++i) qm.triangleQuads[crossed_[i]].push_back(heFace_[h]);
  }
  for (auto& list : qm.triangleQuads) {
    std::sort(list.begin(), list.end());
    list.erase(std::unique(list.begin(), list.end()), list.end());
  }
}

/// The corners of triangle f in its quad's frame from those of the neighbour across its local edge k (placed already,
/// counter-clockwise): f unfolded across that edge into the neighbour's plane, mapped like the edge (a similarity), so
/// that f is counter-clockwise too (a triangle left out of the grid, whose own uv is flipped).
void Extractor::unfoldCorners(QuadMesh& qm, int f, int k) const {
  const int a = mesh_.F(f, k), b = mesh_.F(f, (k + 1) % 3), c = mesh_.F(f, (k + 2) % 3);
  const Eigen::Vector3d pa = mesh_.V.row(a).transpose(), pb = mesh_.V.row(b).transpose(), pc = mesh_.V.row(c).transpose();
  const Eigen::Vector3d e = pb - pa;
  const double e2 = e.squaredNorm();
  // The neighbour's corners at a and b (its st there: the edge is shared, the same chart chain).
  const int g = nbr_[3 * f + k], j = nbrLocal_[3 * f + k]; // g's local edge j runs b -> a
  const Eigen::Vector2d sa = qm.triangleCornerInQuad.row(3 * g + (j + 1) % 3).transpose(),
                        sb = qm.triangleCornerInQuad.row(3 * g + j).transpose();
  if (!(e2 > 0)) return;
  const double along = (pc - pa).dot(e) / e2, across = std::sqrt(std::max(0.0, (pc - pa).squaredNorm() / e2 - along * along));
  const Eigen::Vector2d se = sb - sa, normal(-se.y(), se.x());
  qm.triangleCornerInQuad.row(3 * f + k) = sa.transpose();
  qm.triangleCornerInQuad.row(3 * f + (k + 1) % 3) = sb.transpose();
  qm.triangleCornerInQuad.row(3 * f + (k + 2) % 3) = (sa + along * se + across * normal).transpose();
}

// Vertices: only grid points that are quad corners (and the boundary points of holes.cpp that are), positions by
// barycentric interpolation.
void Extractor::fillVertices(QuadMesh& qm) const {
  std::vector<int> newIndex(grid_.size() + boundaryPoints_.size(), -1);
  int nv = 0;
  for (int q = 0; q < int(qm.Q.rows()); ++q)
    for (int k = 0; k < 4; ++k) {
      int& ni = newIndex[size_t(qm.Q(q, k))];
      if (ni < 0) ni = nv++;
      qm.Q(q, k) = ni;
    }
  qm.V.resize(nv, 3);
  qm.vertexFace.resize(nv);
  qm.vertexBary.resize(nv, 3);
  for (int g = 0; g < int(newIndex.size()); ++g) {
    const int ni = newIndex[size_t(g)];
    if (ni < 0) continue;
    const auto [f, bary] = cornerBarycentric(g);
    qm.vertexFace[ni] = f;
    qm.vertexBary.row(ni) = bary.transpose();
    qm.V.row(ni) = gridPosition(g).transpose();
  }
}

} // namespace tmesh::qex

namespace tmesh {

QuadMesh extractQuadMesh(const Mesh& mesh, const Parametrization& param, const Features& features,
                         const ProgressCallback& progress) {
  // Holes around flipped triangles that no fill closes (two that touch at a corner, odd ones) are grown, a ring of
  // cells at a time, until they can be closed (each again with the progress at its end: the bar does not go back).
  std::vector<qex::Key> excluded;
  const ProgressCallback atEnd = [&](std::string_view stage, double) { return !progress || progress(stage, 1.0); };
  for (int round = 0;; ++round) {
    qex::Extractor extractor(mesh, param, features, round == 0 ? progress : atEnd, excluded);
    QuadMesh qm = extractor.run();
    const bool open = qm.droppedCells > 0 || extractor.doubledSides() > 0;
    if (!open || round == qex::kMaxHoleGrowth || !extractor.growHoles(excluded)) {
      if (extractor.doubledSides() > 0) computeQuadTopology(qm); // throws: names the first side used twice
      return qm;
    }
    TMESH_TRACE("quad extraction: " << qm.droppedCells << " cells left as holes and " << extractor.doubledSides()
                                    << " sides used twice next to " << extractor.flippedTriangles()
                                    << " flipped triangles; grown");
  }
}

} // namespace tmesh
