// Local untangling (Garanzha et al. 2021; the repair of Myles et al. 2010, Section 4, is replaced by it): the
// Untangler's energy sum area * f_eps(J) (its loops on two threads while a core is free) and its L-BFGS, and
// untangle, which grows the region around the bad triangles and runs the epsilon schedule.
#include "parametrization/untangle.h"

#include "detail/cores.h"

#include <algorithm>
#include <climits>
#include <cmath>
#include <optional>

namespace tmesh::param {
namespace {

thread_local double tRepairFaceEvaluations = 0; // repairFaceEvaluationsOnThisThread

// ---------------------------------------------------------------------------------------------------------------
// Local untangling (Garanzha et al. 2021): minimize sum area * f_eps(J) over the unknowns near bad triangles.

struct Untangler {
  const Problem& P;
  const Assembly& a;
  const SpMat& Bcol;                   // = a.B (column access)
  const RowSpMat& Brow;                // a.B in row-major storage
  std::vector<int> opt;                // optimized columns
  std::vector<int> faces;              // energy faces
  double eps = 1;
  static constexpr double lambda = 0.5;

  // The energy faces' rows of B, packed once (pack()) in the order of Brow's entries: row 4 k + r of faces[k] holds
  // entries rowStart[4 k + r] .. rowStart[4 k + r + 1] of (column, its index in opt or -1, value). The sums are the
  // same, in the same order, as over Brow; contiguous, they are most of the repair's time.
  std::vector<int> rowStart, column, local;
  std::vector<double> value, offset, weight; // offset: c0 per row; weight: area * h^2 per face
  // The same entries by optimized column (transpose()): entries columnStart[li] .. columnStart[li + 1] of
  // (packed row 4 k + r, value), in the packed order, so that a column's gradient sums its terms in the order the
  // face-by-face scatter would.
  std::vector<int> columnStart, entryRow;
  std::vector<double> entryValue;
  // Per energy face, written by evaluate: its term of the energy, det J and d term / d (packed row).
  mutable std::vector<double> term, det, rowGradient;
  // The second thread evaluate splits its loops with (a free core taken for the region's repair; see untangle).
  detail::TwoThreads* helper = nullptr;
  static constexpr int kMinParallel = 512; // triangles or unknowns of a loop worth two threads

  Untangler(const Problem& P_, const Assembly& a_, const RowSpMat& Brow_) : P(P_), a(a_), Bcol(a_.B), Brow(Brow_) {}

  static double chi(double D, double e) { return 0.5 * (D + std::sqrt(e * e + D * D)); }
  static double chiPrime(double D, double e) { return 0.5 * (1 + D / std::sqrt(e * e + D * D)); }

  void pack() {
    rowStart.assign(1, 0);
    column.clear(), local.clear(), value.clear(), offset.clear(), weight.clear();
    for (int f : faces) {
      for (int r = 0; r < 4; ++r) {
        offset.push_back(a.c0[4 * f + r]);
        for (RowSpMat::InnerIterator it(Brow, 4 * f + r); it; ++it) {
          column.push_back(int(it.col()));
          local.push_back(localIndex[it.col()]);
          value.push_back(it.value());
        }
        rowStart.push_back(int(column.size()));
      }
      weight.push_back(P.area[f] * P.h * P.h); // target parametric area: O(1) per triangle at any mesh scale
    }
    transpose();
    term.assign(faces.size(), 0), det.assign(faces.size(), 0), rowGradient.assign(4 * faces.size(), 0);
  }

  void transpose() {
    columnStart.assign(opt.size() + 1, 0);
    for (int li : local)
      if (li >= 0) ++columnStart[li + 1];
    for (size_t c = 0; c < opt.size(); ++c) columnStart[c + 1] += columnStart[c];
    entryRow.resize(columnStart.back()), entryValue.resize(columnStart.back());
    std::vector<int> fill(columnStart.begin(), columnStart.end() - 1);
    for (size_t row = 0; row + 1 < rowStart.size(); ++row)
      for (int i = rowStart[row]; i < rowStart[row + 1]; ++i)
        if (local[i] >= 0) entryRow[fill[local[i]]] = int(row), entryValue[fill[local[i]]++] = value[i];
  }

  /// `body(begin, end)` over [0, n): in two halves on two threads with a helper and n large enough to pay for the
  /// handoff, else at once. The halves write disjoint entries, so the result is the same either way.
  template <typename Body>
  void forRange(int n, const Body& body) const {
    if (!helper || !*helper || n < kMinParallel) return body(0, n);
    helper->run([&] { body(0, n / 2); }, [&] { body(n / 2, n); });
  }

  /// Per energy face k in [begin, end): term[k], det[k] and (withGradient) rowGradient[4 k ..].
  void evaluateFaces(const Eigen::VectorXd& x, bool withGradient, int begin, int end) const {
    for (int k = begin; k < end; ++k) {
      const int* rows = &rowStart[4 * size_t(k)];
      Eigen::Vector4d J;
      for (int r = 0; r < 4; ++r) {
        double s = offset[4 * size_t(k) + r];
        for (int i = rows[r]; i < rows[r + 1]; ++i) s += value[i] * x[column[i]];
        J[r] = s / P.h;
      }
      double D = J[0] * J[3] - J[1] * J[2];
      det[k] = D;
      double tr = J.squaredNorm(), c = chi(D, eps), cp = chiPrime(D, eps);
      double f1 = tr / c, f2 = (D * D + 1) / c;
      const double wf = weight[k];
      term[k] = wf * ((1 - lambda) * f1 + lambda * f2);
      if (withGradient) {
        Eigen::Vector4d cof(J[3], -J[2], -J[1], J[0]);
        double dD = (1 - lambda) * (-tr * cp / (c * c)) + lambda * (2 * D / c - (D * D + 1) * cp / (c * c));
        Eigen::Vector4d dJ = (1 - lambda) * 2 * J / c + dD * cof;
        dJ *= wf / P.h;
        for (int r = 0; r < 4; ++r) rowGradient[4 * size_t(k) + r] = dJ[r];
      }
    }
  }

  /// Energy and gradient (w.r.t. the optimized columns) at the full unknown vector x.
  double evaluate(const Eigen::VectorXd& x, Eigen::VectorXd* grad, double* minDet) const {
    const int nFaces = int(faces.size());
    tRepairFaceEvaluations += nFaces;
    forRange(nFaces, [&](int begin, int end) { evaluateFaces(x, grad != nullptr, begin, end); });
    double E = 0, md = INFINITY;
    for (int k = 0; k < nFaces; ++k) E += term[k], md = std::min(md, det[k]);
    if (grad) {
      grad->resize(opt.size());
      forRange(int(opt.size()), [&](int begin, int end) {
        for (int c = begin; c < end; ++c) {
          double g = 0;
          for (int j = columnStart[c]; j < columnStart[c + 1]; ++j) g += rowGradient[entryRow[j]] * entryValue[j];
          (*grad)[c] = g;
        }
      });
    }
    if (minDet) *minDet = md;
    return E;
  }

  std::vector<int> localIndex; // column -> index in opt or -1

  /// L-BFGS on the optimized columns at fixed eps.
  void minimize(Eigen::VectorXd& x, int maxIter) const {
    const int m = 7;
    const int n = int(opt.size());
    std::vector<Eigen::VectorXd> S, Y;
    Eigen::VectorXd g, gNew;
    double E = evaluate(x, &g, nullptr);
    // The trial point: equal to x outside the region's unknowns throughout (only those are written, here and in x),
    // so it is copied whole once instead of twice per iteration (the whole map's unknowns, for a region of a few).
    Eigen::VectorXd xNew = x;
    for (int it = 0; it < maxIter; ++it) {
      Eigen::VectorXd q = -g;
      std::vector<double> alpha(S.size());
      for (int i = int(S.size()) - 1; i >= 0; --i) {
        alpha[i] = S[i].dot(q) / Y[i].dot(S[i]);
        q -= alpha[i] * Y[i];
      }
      if (!S.empty()) q *= S.back().dot(Y.back()) / Y.back().squaredNorm();
      for (size_t i = 0; i < S.size(); ++i) {
        double beta = Y[i].dot(q) / Y[i].dot(S[i]);
        q += (alpha[i] - beta) * S[i];
      }
      if (q.dot(g) >= 0) q = -g; // not a descent direction: fall back to steepest descent
      double step = S.empty() ? std::min(1.0, 0.1 / std::max(1e-30, q.cwiseAbs().maxCoeff())) : 1.0;
      double ENew = E;
      bool accepted = false, haveGradient = false;
      for (int ls = 0; ls < 40; ++ls) {
        for (int i = 0; i < n; ++i) xNew[opt[i]] = x[opt[i]] + step * q[i];
        // The first trial (usually accepted) computes the gradient with the energy; later ones the energy only.
        haveGradient = ls == 0;
        ENew = evaluate(xNew, haveGradient ? &gNew : nullptr, nullptr);
        if (std::isfinite(ENew) && ENew <= E + 1e-4 * step * q.dot(g)) {
          accepted = true;
          break;
        }
        step *= 0.5;
      }
      if (!accepted) break;
      if (!haveGradient) evaluate(xNew, &gNew, nullptr);
      Eigen::VectorXd s(n), y = gNew - g;
      for (int i = 0; i < n; ++i) s[i] = xNew[opt[i]] - x[opt[i]];
      for (int i = 0; i < n; ++i) x[opt[i]] = xNew[opt[i]];
      double dE = E - ENew;
      E = ENew;
      g = gNew;
      if (s.dot(y) > 1e-14) {
        S.push_back(s);
        Y.push_back(y);
        if (int(S.size()) > m) S.erase(S.begin()), Y.erase(Y.begin());
      }
      if (dE < 1e-10 * std::abs(E) || g.norm() < 1e-12 * std::abs(E)) break;
    }
  }
};

} // namespace

double repairFaceEvaluationsOnThisThread() { return tRepairFaceEvaluations; }

/// Local repair of the triangles with det J < minDet; returns the outer iterations run. The region also holds the
/// triangles around `seedVertices`; `eps0` > 0 replaces the initial epsilon (small: the barrier keeps the topology of
/// the start), and `folds` (if set) counts the fold vertices of a candidate: the repair is done only without them.
int untangle(const Mesh& mesh, const Problem& P, const Assembly& a, const RowSpMat& Brow, Eigen::VectorXd& x,
             double minDet, int rings, int maxOuter, const ProgressCallback& progress,
             const std::vector<int>& seedVertices, double eps0,
             const std::function<int(const Eigen::VectorXd&)>& folds, const std::vector<int>* candidates) {
  std::vector<char> inRegion(P.nf, 0);
  std::vector<int> front;
  const auto& om = mesh.om;
  if (candidates) { // ascending, and every triangle with det J < minDet is among them: no pass over the mesh
    for (int f : *candidates)
      if (det2(faceJacobian(P, a, Brow, x, f).transpose()) < minDet) inRegion[f] = 1, front.push_back(f);
  } else {
    const RowMatrixXd J = jacobians(P, a, x);
    for (int f = 0; f < P.nf; ++f)
      if (det2(J.row(f)) < minDet) inRegion[f] = 1, front.push_back(f);
  }
  for (int v : seedVertices)
    for (auto fh : om.vf_range(om.vertex_handle(v)))
      if (!inRegion[fh.idx()]) inRegion[fh.idx()] = 1, front.push_back(fh.idx());
  if (front.empty()) return 0;
  for (int r = 0; r < rings; ++r) {
    std::vector<int> next;
    for (int f : front)
      for (int k = 0; k < 3; ++k)
        for (auto fh : om.vf_range(om.vertex_handle(mesh.F(f, k)))) {
          int g = fh.idx();
          if (!inRegion[g]) inRegion[g] = 1, next.push_back(g);
        }
    front.swap(next);
  }
  Untangler U(P, a, Brow);
  U.localIndex.assign(a.unknown.size(), -1);
  for (int f = 0; f < P.nf; ++f) {
    if (!inRegion[f]) continue;
    for (int r = 0; r < 4; ++r)
      for (RowSpMat::InnerIterator it(U.Brow, 4 * f + r); it; ++it)
        if (U.localIndex[it.col()] < 0) {
          U.localIndex[it.col()] = int(U.opt.size());
          U.opt.push_back(int(it.col()));
        }
  }
  if (U.opt.empty()) return 0;
  std::vector<char> isEnergyFace(P.nf, 0);
  for (int c : U.opt)
    for (SpMat::InnerIterator it(U.Bcol, c); it; ++it) isEnergyFace[it.row() / 4] = 1;
  for (int f = 0; f < P.nf; ++f)
    if (isEnergyFace[f]) U.faces.push_back(f);
  U.pack();
  // A second core while one is free: the region's evaluations split in two (the same sums in the same order).
  std::optional<detail::TwoThreads> helper;
  if (U.faces.size() >= size_t(Untangler::kMinParallel)) U.helper = &helper.emplace();

  double md;
  U.eps = 1.0;
  U.evaluate(x, nullptr, &md);
  if (md < 0) U.eps = std::max(1e-3, 2 * std::abs(md));
  if (eps0 > 0) U.eps = eps0;
  int outer = 0, bestBad = INT_MAX, sinceBest = 0;
  for (; outer < maxOuter; ++outer) {
    reportProgress(progress, kStage, 0.9 + 0.1 * outer / maxOuter);
    double Eprev = U.evaluate(x, nullptr, nullptr);
    U.minimize(x, 100);
    double E = U.evaluate(x, nullptr, &md);
    const int nFolds = folds ? folds(x) : 0;
    if (md >= minDet && nFolds == 0) {
      ++outer;
      break;
    }
    int bad = nFolds;
    for (int f : U.faces) {
      bad += det2(faceJacobian(P, a, U.Brow, x, f).transpose()) < minDet;
    }
    if (bad < bestBad) bestBad = bad, sinceBest = 0;
    else if (++sinceBest >= 10) { // no progress: the configuration is locked by the integer constraints
      ++outer;
      break;
    }
    double sigma = std::max(1 - E / Eprev, 0.1);
    double mu = (1 - sigma) * Untangler::chi(md, U.eps);
    U.eps = md < mu ? 2 * std::sqrt(mu * (mu - md)) : 1e-10;
    U.eps = std::max(U.eps, 1e-12);
  }
  return outer;
}

} // namespace tmesh::param
