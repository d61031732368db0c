// T-mesh optimization (Myles et al. 2010, Section 5.3): trials. An operation is tried on the layout itself; a trial
// records the faces it changed with their new energies, and is either rolled back (end) or committed (commit(), in
// queue.cpp). Rolling back puts back the committed rectangles the trial's validation may have overwritten.
#include "optimization/optimizer.h"

namespace tmesh::opt {

Optimizer::Trial Optimizer::begin() {
  trialFaces_.clear();
  ++trialValue_;
  return {L_.mark(), int(L_.faces().size())};
}

void Optimizer::end(const Trial& t) {
  L_.rollback(t.mark);
  L_.truncateFaces(t.faces);
  // Validation and setRect record rectangles of the trial's state; put back the committed ones.
  for (int f : trialFaces_) dirty_.push_back(f);
  for (int f : dirty_)
    if (f < t.faces && f < int(rects_.size()) && L_.faces()[f].size > 0) {
      const Rect& r = rects_[f];
      L_.setRect(f, r.origin, r.length, r.width);
    }
  dirty_.clear();
  trialFaces_.clear();
  ++trialValue_;
}

void Optimizer::saveRect(int f) {
  if (int(rects_.size()) <= f) rects_.resize(f + 1);
  const LayoutFace& F = L_.faces()[f];
  rects_[f] = {F.origin, F.length, F.width};
}

void Optimizer::setTrialEnergy(int f, double e) {
  if (int(trialStamp_.size()) <= f) {
    trialStamp_.resize(f + 1, 0);
    trialEnergy_.resize(f + 1, 0);
  }
  if (trialStamp_[f] != trialValue_) {
    trialStamp_[f] = trialValue_;
    trialFaces_.push_back(f);
  }
  trialEnergy_[f] = e;
}

double Optimizer::updateTrial(const std::vector<int>& faces, bool validate) {
  for (int f : faces) {
    const double e = faceEnergy(f, validate);
    if (!std::isfinite(e)) return kInf;
    setTrialEnergy(f, e);
  }
  double delta = 0;
  for (int f : trialFaces_) delta += trialEnergy_[f] - committed(f);
  return delta;
}

bool Optimizer::verifyTrial() {
  for (int f : trialFaces_) {
    if (L_.faces()[f].size == 0) continue;
    const double e = faceEnergy(f, true);
    if (!std::isfinite(e) || std::abs(e - trialEnergy_[f]) > 1e-9 * std::max(1.0, e)) return false;
  }
  return true;
}

} // namespace tmesh::opt
