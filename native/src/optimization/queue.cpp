// T-mesh optimization (Myles et al. 2010, Section 5.3): the greedy loop. Every face's operations are tried and
// queued by energy decrease; the best is evaluated again, verified and committed, and the faces it changed and their
// neighbours get new versions (older operations on them go stale) and new operations, until none lowers the energy.
#include "optimization/optimizer.h"

namespace tmesh::opt {

void Optimizer::run() {
  const int nf = int(L_.faces().size());
  energy_.assign(nf, 0);
  version_.assign(nf, 0);
  for (int f = 0; f < nf; ++f) {
    if (!live(f)) continue;
    energy_[f] = faceEnergy(f, true);
    TMESH_REQUIRE(std::isfinite(energy_[f]), "T-mesh optimization: patch " << f << " is not a valid rectangle");
  }
  rects_.resize(nf);
  for (int f = 0; f < nf; ++f) saveRect(f);
  stats.energyBefore = total();
  newRound();
  for (int f = 0; f < nf; ++f) {
    if (live(f)) generate(f);
    if (f % 64 == 0) reportProgress(progress_, "optimize", 0.3 * f / std::max(nf, 1));
  }
  int applied = 0;
  while (!queue_.empty() && applied < opt_.maxOperations) {
    Op op = queue_.top();
    queue_.pop();
    if (op.face >= int(version_.size()) || !live(op.face) || version_[op.face] != op.version) {
      ++stats.stale;
      continue;
    }
    const Trial trial = begin();
    double delta = evaluate(op);
    if (std::isfinite(delta) && !verifyTrial()) { // the full validation disagrees: drop it
      ++stats.rejected;
      delta = kInf;
    }
    if (!(delta < -tolerance())) {
      end(trial);
      continue;
    }
    if (std::abs(delta - op.delta) > 1e-9 * std::max(1.0, std::abs(op.delta))) {
      end(trial); // the neighbourhood changed since the operation was queued: queue it again with its new value
      op.delta = delta;
      queue_.push(op);
      continue;
    }
    commit();
    ++applied;
    if (op.kind == OpKind::Refine) ++stats.refinements;
    if (op.kind == OpKind::Extend) ++stats.extensions;
    if (op.kind == OpKind::Relocate) ++stats.relocations;
    if (applied % 16 == 0)
      reportProgress(progress_, "optimize", 0.3 + 0.7 * applied / double(applied + queue_.size() + 1));
  }
  stats.energyAfter = total();
}

double Optimizer::evaluate(const Op& op) {
  switch (op.kind) {
  case OpKind::Refine:
    return refine(op.face, op.side);
  case OpKind::Extend: {
    Extension x;
    if (!prepareExtension(op.face, op.side, op.param, x) || int(x.strip.size()) < op.param) return kInf;
    return extend(x, op.param);
  }
  case OpKind::Relocate:
    return relocate(op.face, op.side, op.param, nullptr);
  }
  return kInf;
}

void Optimizer::push(int f, OpKind kind, int side, int param, double delta) {
  if (!(delta < -tolerance())) return;
  queue_.push(Op{delta, kind, f, side, param, version_[f]});
}

void Optimizer::generate(int f) {
  const LayoutFace F = L_.faces()[f];
  if (opt_.refine) {
    for (int axis = 0; axis < 2; ++axis) {
      if ((axis == 0 ? F.length : F.width) < 2) continue;
      const Trial t = begin();
      const double d = opt_.maxError > 0 ? refine(f, axis) : refineBySize(f, axis);
      end(t);
      push(f, OpKind::Refine, axis, 0, d);
    }
  }
  if (opt_.extend) {
    for (int j = 0; j < 4; ++j) {
      Extension x;
      if (!prepareExtension(f, j, opt_.maxMoveSteps, x)) continue;
      const auto [bestD, bestDelta] = bestExtension(x);
      if (bestD > 0) push(f, OpKind::Extend, j, bestD, bestDelta);
    }
  }
  if (opt_.relocate) {
    for (int j = 0; j < 4; ++j) {
      for (int sign : {1, -1}) {
        EdgeSet set = sideSet(f, j, sign > 0);
        if (set.edges.empty() || !evaluatedSets_.insert(setKey(set)).second) continue;
        std::pair<int, double> best{0, 0.0}; // only decreases count
        const Trial t = begin();
        relocate(f, j, sign * opt_.maxMoveSteps, &best, &set);
        end(t);
        if (best.first != 0) push(f, OpKind::Relocate, j, best.first, best.second);
      }
    }
  }
}

std::vector<int> Optimizer::neighbours(int f) {
  std::vector<int> out;
  for (int j = 0; j < 4; ++j) {
    for (const auto& fr : sideFrames(f, j)) {
      const int q = L_.quads().adjacentQuad(fr[0], mod4(fr[1] + kOutDir[j]));
      if (q >= 0 && L_.label()[q] >= 0 && L_.label()[q] != f) out.push_back(L_.label()[q]);
    }
  }
  std::sort(out.begin(), out.end());
  out.erase(std::unique(out.begin(), out.end()), out.end());
  return out;
}

void Optimizer::commit() {
  std::vector<int> changed = trialFaces_;
  const int nf = int(L_.faces().size());
  energy_.resize(nf, 0);
  version_.resize(nf, 0);
  std::vector<int> regen;
  for (int f : changed) {
    ++version_[f];
    if (L_.faces()[f].size == 0) {
      if (L_.faces()[f].alive) L_.killFace(f);
      energy_[f] = 0;
      continue;
    }
    energy_[f] = trialEnergy_[f]; // verifyTrial validated it in full
    saveRect(f);
    regen.push_back(f);
  }
  dirty_.clear();
  trialFaces_.clear();
  ++trialValue_;
  std::vector<int> around;
  for (int f : regen)
    for (int g : neighbours(f)) around.push_back(g);
  std::sort(around.begin(), around.end());
  around.erase(std::unique(around.begin(), around.end()), around.end());
  for (int g : around)
    if (std::find(regen.begin(), regen.end(), g) == regen.end()) {
      ++version_[g];
      regen.push_back(g);
    }
  newRound();
  for (int f : regen) generate(f);
}

} // namespace tmesh::opt
