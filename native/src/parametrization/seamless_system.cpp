// The seamless system (Myles et al. 2010, Section 4, step 3): Eliminator's sparse Gaussian elimination with unit
// pivots, and the assembly of the unweighted gradient operator of the reduced problem.
#include "parametrization/seamless_system.h"

#include <algorithm>
#include <climits>
#include <cmath>

namespace tmesh::param {

int Eliminator::addRow(const SparseVec& row) {
  for (auto [j, c] : row) {
    if (elim_[j])
      for (auto [k, a] : def_[j]) add(k, c * a);
    else
      add(j, c);
  }
  SparseVec r = take();
  if (r.empty()) {
    ++redundant_;
    return -1;
  }
  int best = -1, bestPrio = INT_MAX;
  bool bestUnit = false;
  double bestAbs = 0, bestC = 0;
  for (auto [j, c] : r) {
    double a = std::abs(c);
    bool unit = std::abs(a - 1) < 1e-9;
    bool better = best < 0 || (unit && !bestUnit) ||
                  (unit == bestUnit && (prio_[j] < bestPrio || (prio_[j] == bestPrio && a > bestAbs)));
    if (better) best = j, bestPrio = prio_[j], bestUnit = unit, bestAbs = a, bestC = c;
  }
  if (!bestUnit) ++nonUnitPivots_;
  SparseVec d;
  d.reserve(r.size() - 1);
  for (auto [j, c] : r)
    if (j != best) d.emplace_back(j, -c / bestC);
  // Substitute the new definition into the definitions that use `best`.
  std::vector<int> users;
  users.swap(users_[best]);
  for (int u : users) {
    auto& du = def_[u];
    auto it = std::find_if(du.begin(), du.end(), [&](const auto& p) { return p.first == best; });
    if (it == du.end()) continue; // stale or duplicate entry
    double a = it->second;
    du.erase(it);
    for (auto [k, c] : du) add(k, c);
    for (auto [k, c] : d) {
      if (!inAcc_[k]) users_[k].push_back(u);
      add(k, a * c);
    }
    du = take();
  }
  for (auto [k, c] : d) users_[k].push_back(best);
  def_[best] = std::move(d);
  elim_[best] = 1;
  return best;
}

void Eliminator::add(int k, double c) {
  if (!inAcc_[k]) {
    inAcc_[k] = 1;
    touched_.push_back(k);
  }
  acc_[k] += c;
}

SparseVec Eliminator::take() {
  std::sort(touched_.begin(), touched_.end());
  SparseVec r;
  r.reserve(touched_.size());
  for (int k : touched_) {
    if (std::abs(acc_[k]) > 1e-12) r.emplace_back(k, acc_[k]);
    acc_[k] = 0;
    inAcc_[k] = 0;
  }
  touched_.clear();
  return r;
}

Assembly assemble(const Problem& P, const std::vector<char>& fixed, const Eigen::VectorXd& value) {
  Assembly a;
  a.column.assign(P.nFree, -1);
  for (int j = 0; j < P.nFree; ++j)
    if (!fixed[j]) {
      a.column[j] = int(a.unknown.size());
      a.unknown.push_back(j);
    }
  a.c0 = Eigen::VectorXd::Zero(4 * P.nf);
  std::vector<Eigen::Triplet<double>> T;
  T.reserve(size_t(P.nf) * 4 * 3 * 2);
  for (int f = 0; f < P.nf; ++f)
    for (int k = 0; k < 3; ++k) {
      int w = P.cornerWedge[3 * f + k];
      for (int c = 0; c < 2; ++c)
        for (auto [j, coef] : P.wedgeExpr[2 * w + c])
          for (int d = 0; d < 2; ++d) {
            int row = 4 * f + 2 * c + d;
            double g = P.gradPhi[f][k][d] * coef;
            if (a.column[j] >= 0) T.emplace_back(row, a.column[j], g);
            else a.c0[row] += g * value[j];
          }
    }
  a.B.resize(4 * P.nf, int(a.unknown.size()));
  a.B.setFromTriplets(T.begin(), T.end());
  return a;
}

Eigen::VectorXd targets(const Problem& P) {
  Eigen::VectorXd t = Eigen::VectorXd::Zero(4 * P.nf);
  for (int f = 0; f < P.nf; ++f) t[4 * f] = t[4 * f + 3] = P.h;
  return t;
}

} // namespace tmesh::param
