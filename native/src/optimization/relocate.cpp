// T-mesh optimization (Myles et al. 2010, Section 5.3): relocation, moving the regularly attached set RA^c of a
// patch's side by d steps forward (the patch grows) or backward (it shrinks), searching d with a patience bound.
#include "optimization/optimizer.h"

namespace tmesh::opt {

EdgeSet Optimizer::sideSet(int f, int j, bool grow) {
  const auto frames = sideFrames(f, j);
  if (frames.empty()) return {};
  const auto& m = frames[frames.size() / 2];
  FineEdge e{m[0], mod4(m[1] + kOutDir[j])};
  if (!grow) {
    e = L_.across(e);
    if (e.quad < 0) return {};
  }
  return L_.attachedSet(e, true);
}

uint64_t Optimizer::setKey(const EdgeSet& set) const {
  uint64_t best = UINT64_MAX;
  for (const FineEdge& e : set.edges) {
    const int a = 4 * e.quad + e.side;
    const int n = qm_.adjacentQuad(e.quad, e.side);
    const int b = n < 0 ? a : 4 * n + qm_.adjacentSide(e.quad, e.side);
    const uint64_t key = 2 * uint64_t(std::min(a, b)) + (a <= b ? 0 : 1);
    best = std::min(best, key);
  }
  return best;
}

double Optimizer::relocate(int f, int j, int steps, std::pair<int, double>* best, EdgeSet* prepared) {
  if (steps == 0) return kInf;
  EdgeSet set = prepared ? *prepared : sideSet(f, j, steps > 0);
  if (set.edges.empty()) return kInf;
  const int n = std::abs(steps);
  double delta = kInf;
  std::vector<int> faces;
  for (int k = 1; k <= n; ++k) {
    faces.clear();
    for (const FineEdge& e : set.edges) {
      faces.push_back(L_.label()[e.quad]);
      const FineEdge a = L_.across(e);
      if (a.quad >= 0 && L_.label()[a.quad] >= 0) faces.push_back(L_.label()[a.quad]);
    }
    std::sort(faces.begin(), faces.end());
    faces.erase(std::unique(faces.begin(), faces.end()), faces.end());
    dirty_.insert(dirty_.end(), faces.begin(), faces.end());
    if (!L_.moveEdgeSet(set, 1)) return best ? delta : kInf; // moveEdgeSet validated the faces it changed
    delta = updateTrial(faces, false);
    if (!std::isfinite(delta)) return kInf;
    if (best && delta < best->second) *best = {steps > 0 ? k : -k, delta};
    // Search: stop once the energy has not improved for relocationPatience steps (it changes smoothly with the
    // distance; most sets have no better position at all, and every step validates all the faces along the set).
    if (best && k - std::abs(best->first) >= opt_.relocationPatience) break;
  }
  return delta;
}

} // namespace tmesh::opt
