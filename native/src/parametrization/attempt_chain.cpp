// The attempt chain of the parametrization (Myles et al. 2010, Section 4, with the fold avoidance described in
// docs/parametrization.md): cones moved onto feature curves, the plain solve, the unmerged, "onto" and fold-move
// fallbacks, the best result kept; and solveWithConstraints, the alignment's repetition of the kept attempt.
#include "detail/cores.h"
#include "detail/trace.h"
#include "parametrization/cut_graph.h"
#include "parametrization/solve_attempt.h"

#include <algorithm>
#include <cmath>
#include <optional>
#include <sstream>
#include <tuple>

namespace tmesh {
namespace {

using param::Clock;
using param::CutGraph;
using param::buildCutGraph;
using param::computeParametrizationOnce;
using param::secondsSince;
using Speculation = detail::Speculation<Parametrization>;

/// Speculative solves (a variant the chain may need next, on a second core while its own solve runs) only on meshes
/// up to this size: two factorizations at once need twice the memory (754k triangles: 1.8 GiB for one).
constexpr int kMaxSpeculativeTriangles = 200000;

// Order of results: integral first, then fewer flipped / degenerate triangles, then fewer fold vertices, then fewer
// of what leaves holes in the fine quads (branch vertices off the grid, boundary edges off their iso-lines).
std::tuple<int, int, int, int> key(const Parametrization& p) {
  return std::make_tuple(p.integerResidual > 1e-6 ? 1 : 0, p.flippedTriangles + p.degenerateTriangles,
                         p.angleDefectVertices, param::holeCauses(p));
}

const auto clean = std::make_tuple(0, 0, 0, 0);

/// The first two entries of key: integral, then flipped / degenerate triangles (what a finer grid is for).
std::pair<int, int> foldFreeKey(const Parametrization& p) {
  const auto k = key(p);
  return {std::get<0>(k), std::get<1>(k)};
}

void traceAttempt(const std::string& name, const Mesh& mesh, const ParametrizationOptions& o,
                  const ParametrizationAttempt& a) {
  TMESH_TRACE("param attempt '" << name << "' (" << mesh.numFaces() << " triangles, unit " << o.unitInEdgeLengths
                                << "): " << a.seconds << " s, " << a.passes << " passes, continuous flips "
                                << a.continuousFlips << ", stiffening " << a.stiffeningIterations << ", flipped "
                                << a.flippedTriangles << ", degenerate " << a.degenerateTriangles << ", folds "
                                << a.angleDefectVertices << ", repair work " << std::lround(a.repairWork));
}

void markOnto(Parametrization& p) {
  p.conesMovedOntoFeatures = true;
  p.warnings.push_back("cones next to feature curves were moved onto them (a second solve; the first left folds)");
}

/// The solves of computeParametrization so far, in the order run, and the results its steps compare.
struct AttemptChain {
  AttemptChain(const Mesh& mesh_, const Features& features_, const CrossField& field_,
               const ParametrizationOptions& options, const ProgressCallback& progress_);

  const Mesh& mesh;
  const Features& features;
  const CrossField& field;
  detail::SerializedProgress serialized; // the chain's solves and a speculative one report through it
  const ProgressCallback progress;
  const Clock::time_point t0;
  ParametrizationOptions opt;
  bool haveFeatures = false;
  std::vector<ParametrizationAttempt> attempts;
  std::optional<Parametrization> moved, earlyOnto;
  Parametrization best;
  bool onto = false, triedOnto = false;
  Speculation plainSolve; // "plain", started beside an early "onto" that may not be clean (declared last: destroyed first)

  Parametrization solveOnce(const std::string& name, const ParametrizationOptions& o, double ontoDistance,
                            const std::vector<std::array<int, 2>>& moves);
  Parametrization logged(const std::string& name, const ParametrizationOptions& o, double ontoDistance,
                         const std::vector<std::array<int, 2>>& moves, Parametrization p);
  Parametrization taken(const std::string& name, const ParametrizationOptions& o, double ontoDistance,
                        Speculation& solve);
  bool mayRunBeside() const;
  Speculation speculate(const ParametrizationOptions& o, double ontoDistance);
  std::vector<std::array<int, 2>> featureMovesAt(double ontoDistance) const;
  void finish(Parametrization& p);
  std::optional<Parametrization> tryMovedCones();
  std::optional<Parametrization> tryEarlyOnto();
  void solvePlain();
  void tryUnmerged();
  bool tryOnto();
  void tryFoldMoves();
};

AttemptChain::AttemptChain(const Mesh& mesh_, const Features& features_, const CrossField& field_,
                           const ParametrizationOptions& options, const ProgressCallback& progress_)
    : mesh(mesh_), features(features_), field(field_), serialized(progress_),
      progress([this](std::string_view stage, double fraction) { return serialized(stage, fraction); }),
      t0(Clock::now()), opt(options) {
  validate(opt);
  param::checkInputSizes(mesh, features, field); // before any cut graph is built
  haveFeatures = std::any_of(features.isFeatureEdge.begin(), features.isFeatureEdge.end(),
                             [](char c) { return c != 0; });
}

Parametrization AttemptChain::solveOnce(const std::string& name, const ParametrizationOptions& o, double ontoDistance,
                                        const std::vector<std::array<int, 2>>& moves) {
  return logged(name, o, ontoDistance, moves,
                computeParametrizationOnce(mesh, features, field, o, progress, ontoDistance, moves));
}

/// A solve's result named and logged as an attempt of the chain (in the order the chain takes the results).
Parametrization AttemptChain::logged(const std::string& name, const ParametrizationOptions& o, double ontoDistance,
                                     const std::vector<std::array<int, 2>>& moves, Parametrization p) {
  p.attempts.front().name = name;
  p.setup = {ontoDistance, moves, o.mergeCloseSingularities, o.maxReleasePasses};
  attempts.push_back(p.attempts.front());
  traceAttempt(name, mesh, o, attempts.back());
  return p;
}

/// A speculative solve's result (it ran beside the chain's previous solve), logged where the chain takes it.
Parametrization AttemptChain::taken(const std::string& name, const ParametrizationOptions& o, double ontoDistance,
                                    Speculation& solve) {
  Parametrization p = solve.take();
  p.attempts.front().speculative = true;
  return logged(name, o, ontoDistance, {}, std::move(p));
}

/// Whether a solve may run beside the chain's own now: a free core, and a mesh small enough for two factorizations.
bool AttemptChain::mayRunBeside() const {
  return mesh.numFaces() <= kMaxSpeculativeTriangles && detail::TakenCore::anyFree();
}

/// The solve of a variant with no cone moves of its own (`ontoDistance` as in computeParametrizationOnce) started on
/// a free core, if there is one, for the chain to take where it would have solved it (the same result, earlier) or
/// to abandon. The variants are independent solves, so what runs beside what changes no result.
Speculation AttemptChain::speculate(const ParametrizationOptions& o, double ontoDistance) {
  if (!mayRunBeside()) return {};
  return Speculation(
      [this, o, ontoDistance](const ProgressCallback& checked) {
        return computeParametrizationOnce(mesh, features, field, o, checked, ontoDistance, {});
      },
      [this] { return serialized.goOn(); });
}

/// The cones a solve at `ontoDistance` moves onto feature curves (its cut graph's, as computeParametrizationOnce
/// builds it).
std::vector<std::array<int, 2>> AttemptChain::featureMovesAt(double ontoDistance) const {
  return buildCutGraph(mesh, field.faceDir, features.isFeatureEdge, opt.mergeCloseSingularities, ontoDistance, {})
      .featureMoves;
}

void AttemptChain::finish(Parametrization& p) {
  p.attempts = attempts;
  p.totalSeconds = secondsSince(t0);
  p.repairWork = 0;
  for (const ParametrizationAttempt& a : attempts) p.repairWork += a.repairWork;
}

// First: every +-1/4 cone within coneFeatureDistance of a feature curve moved onto it, then within half that
// distance; each a single solve (no release passes: the point is a clean map with every feature on its iso-line).
// The first clean result ends here. (Which cones must move is not monotone in the distance: fandisk subdivided
// once is clean at 0.2 but not at 0.1, twice at 0.1 but not at 0.15 or 0.2.)
std::optional<Parametrization> AttemptChain::tryMovedCones() {
  if (!opt.moveConesOntoFeatures || !haveFeatures || opt.coneFeatureDistance <= 0) return std::nullopt;
  ParametrizationOptions single = opt;
  single.maxReleasePasses = 0;
  const double far = opt.coneFeatureDistance * mesh.stats.diagonal, near = 0.5 * far;
  // The half distance runs beside the full one where a core is free (it is needed unless the full one is clean); the
  // same cones moved at the half distance (casting: all 69 paths are shorter) would repeat the same solve.
  std::optional<bool> nearMovesOthers;
  Speculation nearSolve;
  if (mayRunBeside()) {
    nearMovesOthers = featureMovesAt(near) != featureMovesAt(far);
    if (*nearMovesOthers) nearSolve = speculate(single, near);
  }
  for (double fraction : {1.0, 0.5}) {
    const double onto = fraction < 1 ? near : far;
    std::ostringstream name;
    name << "moved " << fraction * opt.coneFeatureDistance;
    if (fraction < 1 && !nearMovesOthers.value_or(featureMovesAt(near) != moved->featureConeMoves)) break;
    Parametrization p = fraction < 1 && nearSolve.running() ? taken(name.str(), single, onto, nearSolve)
                                                            : solveOnce(name.str(), single, onto, {});
    p.conesMovedOntoFeatures = !p.featureConeMoves.empty();
    if (key(p) == clean) {
      finish(p);
      return p;
    }
    if (!moved || key(p) < key(*moved)) moved = std::move(p);
  }
  return std::nullopt;
}

// Otherwise the cones stay where the field put them, and the fallbacks below run. The nearest variant of the failed
// moves comes first: only the cones one edge from a feature curve moved onto it (with release passes). Casting ends
// here, clean (the plain solve before it took 5 release passes, 35 s of 57, and left 19 fold vertices); where it
// is not clean (rockerarm) its result waits for tryOnto below instead of being solved again. The plain solve that
// follows an "onto" which is not clean runs beside it where a core is free.
std::optional<Parametrization> AttemptChain::tryEarlyOnto() {
  if (moved) {
    if (mayRunBeside() && !featureMovesAt(-1.0).empty())
      plainSolve = speculate(opt, 0.0);
    earlyOnto = solveOnce("onto", opt, -1.0, {});
    if (key(*earlyOnto) == clean) {
      markOnto(*earlyOnto);
      finish(*earlyOnto);
      return *earlyOnto;
    }
  }
  return std::nullopt;
}

// An "onto" that moved no cone (none is one edge from a feature curve) was the plain solve: it is not solved again
// (fandisk subdivided twice: the same four solves twice, ~10 s); tryOnto below then finds it no better, as before.
void AttemptChain::solvePlain() {
  best = [&] {
    if (!earlyOnto || !earlyOnto->featureConeMoves.empty())
      return plainSolve.running() ? taken("plain", opt, 0.0, plainSolve) : solveOnce("plain", opt, 0.0, {});
    Parametrization plain = *earlyOnto;
    plain.setup.onto = 0.0;
    return plain;
  }();
}

void AttemptChain::tryUnmerged() {
  if (best.integerResidual > 1e-6 && opt.mergeCloseSingularities) {
    // KNOWN: on some meshes (a small sample part) the merges leave cone coordinates that no rounded variable fixes
    // (half-integers after the solve); solve without merging then.
    opt.mergeCloseSingularities = false;
    Parametrization plain = solveOnce("unmerged", opt, 0.0, {});
    if (key(plain) < key(best)) {
      best = std::move(plain);
      earlyOnto.reset(); // solved with the merges: tryOnto solves again without them
    } else {
      opt.mergeCloseSingularities = true;
    }
  }
}

// A second solve with cones one edge from feature curves moved onto them; kept if better.
bool AttemptChain::tryOnto() {
  triedOnto = true;
  if (!opt.moveConesOntoFeatures || !haveFeatures) return false;
  Parametrization second = earlyOnto ? std::move(*earlyOnto) : solveOnce("onto", opt, -1.0, {});
  earlyOnto.reset();
  if (!(key(second) < key(best))) return false;
  onto = true;
  markOnto(second);
  best = std::move(second);
  return true;
}

// Cones folded into a 90-degree vertex next to a 720-degree one: move each onto that neighbour and solve again.
void AttemptChain::tryFoldMoves() {
  const auto& om = mesh.om;
  std::vector<std::array<int, 2>> moves;
  Parametrization current = best; // the moves accumulate from the latest result, the best one is kept
  // Cone indices and matchings the cut graph makes of a list of moves: moves it does not apply (across a feature
  // edge, or undone by a merge) leave them as they were and would repeat the last solve (casting subdivided once:
  // two such solves of 80-100 s each).
  const double ontoDistance = onto ? -1.0 : 0.0;
  const auto cones = [&](const std::vector<std::array<int, 2>>& m) {
    CutGraph g = buildCutGraph(mesh, field.faceDir, features.isFeatureEdge, opt.mergeCloseSingularities,
                               ontoDistance, m);
    return std::make_pair(std::move(g.quarter), std::move(g.matching));
  };
  std::optional<decltype(cones(moves))> solvedCones; // of current's moves, built when first needed
  for (int pass = 0; pass < opt.maxFoldMovePasses && current.angleDefectVertices > 0; ++pass) {
    const std::vector<int> folds = angleDefectVertices(mesh, current.uv, current.vertexQuarterIndex);
    std::vector<char> isFold(mesh.numVertices(), 0);
    for (int v : folds) isFold[v] = 1;
    const size_t before = moves.size();
    for (int c : folds) {
      if (current.vertexQuarterIndex[c] == 0) continue;
      for (auto n : om.vv_range(om.vertex_handle(c)))
        if (isFold[n.idx()] && current.vertexQuarterIndex[n.idx()] == 0) {
          moves.push_back({c, n.idx()});
          break;
        }
    }
    if (moves.size() == before) break;
    if (!solvedCones) solvedCones = cones(current.setup.moves);
    auto next = cones(moves);
    if (next == *solvedCones) break;
    solvedCones = std::move(next);
    current = solveOnce("fold moves " + std::to_string(moves.size()), opt, ontoDistance, moves);
    current.conesMovedOntoFeatures = onto;
    current.foldMoves = int(moves.size());
    if (key(current) < key(best)) {
      best = current;
      best.warnings.push_back(std::to_string(moves.size()) +
                              " folded cones were moved onto their 720-degree neighbour and solved again");
    }
    if (key(current) > key(best)) break; // worse than the best: stop
  }
}

} // namespace

Parametrization computeParametrization(const Mesh& mesh, const Features& features, const CrossField& field,
                                       const ParametrizationOptions& options, const ProgressCallback& progress) {
  AttemptChain chain(mesh, features, field, options, progress);
  if (std::optional<Parametrization> p = chain.tryMovedCones()) return std::move(*p);
  if (std::optional<Parametrization> p = chain.tryEarlyOnto()) return std::move(*p);
  chain.solvePlain();
  chain.tryUnmerged();
  // Flips: cones next to features first. Fold vertices alone: the cheaper targeted moves first.
  if (std::get<1>(key(chain.best)) > 0) chain.tryOnto();
  if (key(chain.best) != clean) chain.tryFoldMoves();
  if (key(chain.best) != clean && !chain.triedOnto && chain.tryOnto()) chain.tryFoldMoves();
  if (chain.moved && key(*chain.moved) < key(chain.best)) chain.best = std::move(*chain.moved);
  chain.finish(chain.best);
  return std::move(chain.best);
}

Parametrization solveAgainOnFinerGrid(const Mesh& mesh, const Features& features, const CrossField& field,
                                      const ParametrizationOptions& options, const Parametrization& previous,
                                      const ProgressCallback& progress, bool wholeChain) {
  const auto t0 = Clock::now();
  ParametrizationOptions o = options;
  validate(o);
  o.mergeCloseSingularities = previous.setup.mergeCloseSingularities;
  Parametrization p =
      computeParametrizationOnce(mesh, features, field, o, progress, previous.setup.onto, previous.setup.moves);
  p.setup = previous.setup;
  p.setup.maxReleasePasses = o.maxReleasePasses;
  p.attempts.front().name = "finer grid";
  p.conesMovedOntoFeatures = previous.conesMovedOntoFeatures;
  p.foldMoves = previous.foldMoves;
  p.totalSeconds = secondsSince(t0);
  traceAttempt("finer grid", mesh, o, p.attempts.front());
  // Not fold-free: the whole chain at this unit too (the perturbed casting of the robustness tests is clean only so),
  // the better of the two kept.
  if (wholeChain && foldFreeKey(p) != std::make_pair(0, 0)) {
    Parametrization chain = computeParametrization(mesh, features, field, options, progress);
    const double work = p.repairWork + chain.repairWork;
    if (foldFreeKey(chain) <= foldFreeKey(p)) p = std::move(chain);
    p.repairWork = work;
  }
  return p;
}

Parametrization solveWithConstraints(const Mesh& mesh, const Features& features, const CrossField& field,
                                     const ParametrizationOptions& options, const Parametrization& previous,
                                     const std::vector<ParamConstraint>& constraints,
                                     const ProgressCallback& progress) {
  const auto t0 = Clock::now();
  ParametrizationOptions o = options;
  o.mergeCloseSingularities = previous.setup.mergeCloseSingularities;
  // The feature edges the earlier solve released stay released; no further release passes.
  o.maxReleasePasses = 0; // (one more pass did not clean casting's constrained solves, at twice the time)
  Parametrization p = computeParametrizationOnce(mesh, features, field, o, progress, previous.setup.onto,
                                                 previous.setup.moves, constraints, previous.isReleasedFeatureEdge,
                                                 previous.eliminationOrder, previous.eliminationFactorEntries);
  p.releasedFeatureEdges = previous.releasedFeatureEdges;
  p.releasePasses = previous.releasePasses;
  TMESH_CHECK(p.isCutEdge == previous.isCutEdge && p.edgeRotation == previous.edgeRotation &&
                  p.faceCombing == previous.faceCombing,
              "the constrained parametrization did not rebuild the earlier cut graph");
  p.setup = previous.setup;
  p.attempts.front().name = "constrained";
  p.conesMovedOntoFeatures = previous.conesMovedOntoFeatures;
  p.foldMoves = previous.foldMoves;
  p.totalSeconds = secondsSince(t0);
  return p;
}

} // namespace tmesh
