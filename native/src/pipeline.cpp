#include "tmesh/pipeline.h"
#include "tmesh/limits.h"

#include "detail/components.h"
#include "detail/cores.h"
#include "detail/mesh_prepare.h"
#include "detail/param_stage.h"
#include "detail/trace.h"

#include <sys/resource.h>

#include <algorithm>
#include <chrono>
#include <climits>
#include <cmath>
#include <iomanip>
#include <sstream>
#include <atomic>
#include <exception>
#include <functional>
#include <mutex>
#include <thread>
#include <fstream>
#include <numeric>
#include <optional>

namespace tmesh {
namespace {

using detail::ClosedOverFlips;
using detail::FinerGrids;
using detail::kFinerGrids;
using detail::kLastResortMaxFineQuads;
using detail::keepClosedOverFlips;
using detail::recordParamStats;
using detail::runParametrization;

const char* kStageNames[] = {"info", "field", "param", "align", "tmesh", "optimize", "fit"};

class StageTimer {
public:
  explicit StageTimer(nlohmann::ordered_json& seconds, const char* name) : seconds_(seconds), name_(name) {}
  ~StageTimer() {
    if (!stopped_) stop();
  }
  void stop() {
    if (stopped_) return;
    seconds_[name_] = std::chrono::duration<double>(std::chrono::steady_clock::now() - start_).count();
    stopped_ = true;
  }

private:
  nlohmann::ordered_json& seconds_;
  const char* name_;
  std::chrono::steady_clock::time_point start_ = std::chrono::steady_clock::now();
  bool stopped_ = false;
};

/// Runs job(i) for i in [0, count) on up to `threads` threads (each index once, results by index, so the outcome does
/// not depend on the scheduling). Progress calls are serialized. The first exception other than a part's own
/// failure (which job records) is rethrown after every thread has stopped; a Cancelled stops the others at their next
/// progress call.
void forEachPart(size_t count, unsigned threads, const ProgressCallback& progress,
                 const std::function<void(size_t, const ProgressCallback&)>& job) {
  detail::SerializedProgress serial(progress);
  std::atomic<bool> stop{false};
  const ProgressCallback serialized = [&](std::string_view stage, double fraction) {
    return !stop && serial(stage, fraction);
  };
  std::atomic<size_t> next{0};
  std::exception_ptr failure;
  std::mutex failureMutex;
  auto work = [&] {
    for (size_t i = next++; i < count && !stop; i = next++) {
      try {
        job(i, serialized);
      } catch (...) {
        std::lock_guard<std::mutex> lock(failureMutex);
        if (!failure) failure = std::current_exception();
        stop = true;
      }
    }
  };
  std::vector<std::thread> pool;
  for (unsigned t = 1; t < std::min<size_t>(threads, count); ++t)
    pool.emplace_back([&, core = detail::TakenCore::take()] { work(); });
  work();
  for (auto& t : pool) t.join();
  if (failure) std::rethrow_exception(failure);
}

/// Runs one part's job; a part's own failure (AlgorithmFailure, InvalidInput) becomes its error and `failure`.
template <typename Job>
void runPart(ComponentPart& part, std::exception_ptr& failure, Job job) {
  try {
    part.result = std::make_shared<LayoutResult>(job());
  } catch (const AlgorithmFailure& e) {
    part.result.reset(), part.error = e.what(), failure = std::current_exception();
  } catch (const InvalidInput& e) {
    part.result.reset(), part.error = e.what(), failure = std::current_exception();
  }
}

/// Throws the first part's failure when no part was laid out.
void rethrowIfNoPartLaidOut(const std::vector<ComponentPart>& parts, const std::vector<std::exception_ptr>& failures) {
  for (const ComponentPart& part : parts)
    if (part.result) return;
  for (const auto& f : failures)
    if (f) std::rethrow_exception(f);
}

/// Adds the parts' seconds per stage to `seconds` (not their own totals; not "info" when `seconds` has the whole
/// mesh's own).
void addPartSeconds(const std::vector<ComponentPart>& parts, nlohmann::ordered_json& seconds) {
  const bool ownInfo = seconds.contains("info");
  for (const ComponentPart& part : parts) {
    if (!part.result || !part.result->stats.contains("seconds")) continue;
    for (const auto& [stage, value] : part.result->stats["seconds"].items())
      if (stage != "total" && stage != "rerun" && !(ownInfo && stage == "info"))
        seconds[stage] = seconds.value(stage, 0.0) + value.get<double>();
  }
}

/// Whether a layout's fine quads leave flipped triangles out (the param stage's last resort, keepClosedOverFlips).
bool leavesFlipsOut(const LayoutResult& r) { return r.quads && r.quads->maskedTriangles > 0; }

/// One part at the whole mesh's scale (options); when that fails (or ends in the param stage's last resort) and
/// `mayRescale`, and the part's own automatic edge length is less than half of it (a stray sliver triangle beside the
/// rest: remeshed at the whole mesh's length it is a strip narrower than the grid), once more at its own scale, with a
/// warning; a last resort there too keeps the first.
LayoutResult layOutPart(const RowMatrixXd& V, const RowMatrixXi& F, const PipelineOptions& options, bool mayRescale,
                        const RowMatrixXi& edges, const ProgressCallback& progress) {
  std::optional<LayoutResult> first;
  std::exception_ptr firstFailure;
  std::string failure;
  try {
    first = runPipeline(V, F, options, edges, progress);
    if (!mayRescale || !leavesFlipsOut(*first)) return std::move(*first);
    failure = "its flipped triangles were left out of the fine quads";
  } catch (const AlgorithmFailure& e) {
    if (!mayRescale) throw;
    firstFailure = std::current_exception();
    failure = e.what();
  }
  // The first layout when there is one, else its failure.
  const auto keepFirst = [&]() -> LayoutResult {
    if (!first) std::rethrow_exception(firstFailure);
    return std::move(*first);
  };
  MeshOptions own = options.mesh;
  own.remeshEdgeLength = 0;
  const double length = detail::automaticRemeshEdgeLength(buildMesh(V, F, own), own);
  if (!(length < 0.5 * options.mesh.remeshEdgeLength)) return keepFirst();
  PipelineOptions rescaled = options;
  rescaled.mesh.remeshEdgeLength = 0;
  std::optional<LayoutResult> r;
  try {
    r = runPipeline(V, F, rescaled, edges, progress);
  } catch (const AlgorithmFailure&) {
    if (first) return std::move(*first);
    throw;
  }
  if (first && leavesFlipsOut(*r)) return std::move(*first);
  r->warnings.push_back(std::string("at the whole mesh's edge length (") + std::to_string(options.mesh.remeshEdgeLength) +
                        ") this part failed (" + failure + "); it was laid out at its own scale");
  return std::move(*r);
}

/// Lays out each edge-connected component of result.mesh on its own (in parallel, one part per core) and merges the
/// parts (detail::mergeParts). A part that fails is a warning; only when every part fails is the first part's error
/// thrown.
LayoutResult layOutComponents(LayoutResult whole, const PipelineOptions& options, const RowMatrixXi& userEdges,
                              nlohmann::ordered_json seconds, std::chrono::steady_clock::time_point start,
                              const ProgressCallback& progress) {
  const std::vector<std::vector<int>> components = detail::meshComponents(whole.mesh);
  std::vector<ComponentPart> parts(components.size());
  std::vector<RowMatrixXd> V(components.size());
  std::vector<RowMatrixXi> F(components.size()), edges(components.size());
  for (size_t i = 0; i < components.size(); ++i)
    detail::componentArrays(whole.mesh, components[i], userEdges, parts[i], V[i], F[i], edges[i]);
  std::vector<std::exception_ptr> failures(components.size());
  PipelineOptions partOptions = options;
  partOptions.mesh.mergeDuplicateVertices = false; // a part of a repaired mesh: its split copies stay apart
  if (partOptions.mesh.remeshEdgeLength == 0) // every part remeshed (if at all) at the whole mesh's scale
    partOptions.mesh.remeshEdgeLength = detail::automaticRemeshEdgeLength(whole.mesh, options.mesh);
  forEachPart(components.size(), unsigned(detail::libraryThreads()), progress,
              [&](size_t i, const ProgressCallback& partProgress) {
                runPart(parts[i], failures[i], [&] {
                  return layOutPart(V[i], F[i], partOptions, options.mesh.remeshEdgeLength == 0, edges[i],
                                    partProgress);
                });
              });
  whole.parts = std::move(parts);
  rethrowIfNoPartLaidOut(whole.parts, failures);
  detail::mergeParts(whole, options.mesh);
  addPartSeconds(whole.parts, seconds);
  whole.stats["peak_rss_mb"] = peakRssMb();
  seconds["total"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  whole.stats["seconds"] = seconds;
  return whole;
}

/// rerunPipeline on a result of several parts: each part laid out before runs again from `from`, then they are merged.
LayoutResult rerunComponents(const LayoutResult& previous, const PipelineOptions& options, Stage from,
                             const ProgressCallback& progress) {
  const auto start = std::chrono::steady_clock::now();
  LayoutResult whole;
  whole.mesh = previous.mesh;
  whole.warnings = previous.mesh.warnings;
  for (const char* key : {"vertices", "triangles", "edges", "euler_characteristic", "boundary_loops", "components",
                          "genus", "sharp_edges"})
    if (previous.stats.contains(key)) whole.stats[key] = previous.stats[key];
  whole.parts = previous.parts;
  std::vector<std::exception_ptr> failures(whole.parts.size());
  forEachPart(whole.parts.size(), unsigned(detail::libraryThreads()), progress,
              [&](size_t i, const ProgressCallback& partProgress) {
                ComponentPart& part = whole.parts[i];
                if (!part.result) return;
                const std::shared_ptr<const LayoutResult> before = part.result;
                runPart(part, failures[i], [&] { return rerunPipeline(*before, options, from, partProgress); });
              });
  rethrowIfNoPartLaidOut(whole.parts, failures);
  detail::mergeParts(whole, MeshOptions{});
  nlohmann::ordered_json seconds = nlohmann::ordered_json::object();
  addPartSeconds(whole.parts, seconds);
  whole.stats["rerun_from"] = stageName(from);
  whole.stats["peak_rss_mb"] = peakRssMb();
  seconds["rerun"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  whole.stats["seconds"] = seconds;
  return whole;
}

/// Keys of the align stage (dropped by a rerun that starts there).
const char* const kAlignKeys[] = {"align_pairs", "align_constraints", "align_redundant", "aligned_pairs",
                                  "align_graph_aligned_before", "align_graph_aligned_after", "align_applied",
                                  "align_solves", "align_graph_seconds", "align_dropped"};

/// Singularity alignment (Section 6) after the first parametrization: the fine quads of the first solve, the
/// adjacency graph and the constraints, a second solve with them and its fine quads. The second result replaces the
/// first only if it is as clean (integral, no flipped / degenerate triangles, no more fold vertices) and its quads
/// extract; otherwise the first stays, with a warning. Sets result.quads either way.
void alignParametrization(LayoutResult& result, const PipelineOptions& options, const ProgressCallback& progress) {
  const Parametrization& first = *result.param;
  const Mesh& mesh = result.mesh;
  validate(options.align); // maxSolves, before the adjacency graph is built
  reportProgress(progress, "align", 0.0);
  SingularityAlignment al = findSingularityAlignment(mesh, first, *result.quads, options.align);
  for (const auto& w : al.warnings) result.warnings.push_back(w);
  // Pairs already aligned keep their constraint (the first solution satisfies it); the misaligned ones are what a
  // solve can fail on.
  std::vector<size_t> misaligned;
  for (size_t i = 0; i < al.pairs.size(); ++i)
    if (al.pairs[i].selected && al.pairs[i].mismatch > 0) misaligned.push_back(i);
  std::string why;
  int previousBad = INT_MAX; // bad triangles + fold vertices of the previous solve
  while (!misaligned.empty() && al.stats.solves < options.align.maxSolves) {
    ++al.stats.solves;
    why.clear();
    std::optional<Parametrization> p;
    try {
      p = solveWithConstraints(mesh, *result.features, *result.field, options.param, first, al.constraints(), progress);
    } catch (const AlgorithmFailure& e) {
      why = e.what();
      break;
    }
    {
      const ParametrizationAttempt& a = p->attempts.front();
      TMESH_TRACE("align solve " << al.stats.solves << " (" << misaligned.size() << " misaligned pairs): " << a.seconds
                                 << " s, stiffening " << a.stiffeningIterations << ", flipped " << a.flippedTriangles
                                 << ", degenerate " << a.degenerateTriangles << ", folds " << a.angleDefectVertices
                                 << ", repair " << p->repairSeconds << " s");
    }
    if (p->integerResidual > 1e-6) why = "its integer variables are not integral";
    else if (p->flippedTriangles + p->degenerateTriangles > 0)
      why = std::to_string(p->flippedTriangles + p->degenerateTriangles) + " triangles are flipped or degenerate";
    else if (p->angleDefectVertices > first.angleDefectVertices)
      why = std::to_string(p->angleDefectVertices) + " fold vertices";
    if (why.empty()) {
      try {
        QuadMesh q = extractQuadMesh(mesh, *p, *result.features, progress);
        if (q.droppedCells > result.quads->droppedCells) {
          why = std::to_string(q.droppedCells) + " grid cells of its fine quads are holes";
          break;
        }
        // Holes closed with quads are repairs too: not more of them than the first (its branch vertices off the grid
        // are not snapped as the first's are, and the cells around them are such holes).
        if (q.droppedCells + q.filledHoles > result.quads->droppedCells + result.quads->filledHoles) {
          why = std::to_string(q.filledHoles) + " holes of its fine quads had to be closed with quads (the first: " +
                std::to_string(result.quads->filledHoles) + ")";
          break;
        }
        al.stats.redundant = p->redundantConstraints;
        for (const SingularPair& pair : al.pairs)
          al.stats.alignedAfter += std::abs(evaluateConstraint(*p, pair.constraint)) < 0.5;
        std::vector<ParametrizationAttempt> attempts = first.attempts;
        attempts.insert(attempts.end(), p->attempts.begin(), p->attempts.end());
        p->attempts = std::move(attempts);
        result.firstParam = std::move(*result.param);
        result.firstQuads = std::move(*result.quads);
        result.param = std::move(*p);
        result.quads = std::move(q);
        al.stats.applied = true;
      } catch (const AlgorithmFailure& e) {
        why = e.what();
      }
      break;
    }
    // Fewer pairs gave a worse map than more pairs: the conflicts are not where the drops look (casting); stop.
    const int bad = p->flippedTriangles + p->degenerateTriangles + p->angleDefectVertices;
    if (bad > previousBad) break;
    previousBad = bad;
    // Drop the misaligned pairs whose cones are nearest (in vertex rings) to the flips and folds, and solve again.
    std::vector<int> ring(mesh.numVertices(), -1), front;
    auto seed = [&](int v) {
      if (ring[v] < 0) ring[v] = 0, front.push_back(v);
    };
    for (int f : flippedTriangles(mesh, p->uv))
      for (int k = 0; k < 3; ++k) seed(mesh.F(f, k));
    for (int v : angleDefectVertices(mesh, p->uv, p->vertexQuarterIndex)) seed(v);
    for (size_t i = 0; i < front.size(); ++i)
      for (auto n : mesh.om.vv_range(mesh.om.vertex_handle(front[i])))
        if (ring[n.idx()] < 0) ring[n.idx()] = ring[front[i]] + 1, front.push_back(n.idx());
    auto distanceOf = [&](size_t i) {
      const int a = ring[al.pairs[i].from], b = ring[al.pairs[i].to];
      return a < 0 ? b : b < 0 ? a : std::min(a, b);
    };
    int nearest = INT_MAX;
    for (size_t i : misaligned)
      if (distanceOf(i) >= 0) nearest = std::min(nearest, distanceOf(i));
    std::vector<size_t> keep;
    for (size_t i : misaligned) {
      if (nearest == INT_MAX || distanceOf(i) == nearest) {
        al.pairs[i].selected = false;
        al.pairs[i].dropped = "conflict";
        --al.stats.selected;
        ++al.stats.droppedConflict;
      } else {
        keep.push_back(i);
      }
    }
    misaligned = std::move(keep);
  }
  if (!al.stats.applied) al.stats.alignedAfter = al.stats.alignedBefore; // the first parametrization stays
  if (!al.stats.applied && al.stats.solves > 0)
    result.warnings.push_back("alignment: no constrained parametrization was clean (" + why +
                              "); the unaligned one is kept");
  reportProgress(progress, "align", 1.0);
  result.alignment = std::move(al);
}

/// The align stage: runs when it is enabled, reached (until) and the first parametrization gave fine quads; records
/// where its warnings start. The quad warning of the final fine quads is added here too (one place for both paths).
void runAlignment(LayoutResult& result, const PipelineOptions& options, Stage until, nlohmann::ordered_json& seconds,
                  const ProgressCallback& progress) {
  result.stageWarningStart.resize(int(Stage::Fit) + 1, 0);
  result.stageWarningStart[int(Stage::Align)] = result.warnings.size();
  if (result.quads && options.align.enabled && int(until) >= int(Stage::Align)) {
    StageTimer timer(seconds, "align");
    alignParametrization(result, options, progress);
    timer.stop();
    result.stagesRun.push_back(Stage::Align);
    const AlignmentStats& a = result.alignment->stats;
    auto& stats = result.stats;
    if (a.applied) recordParamStats(result);
    stats["align_pairs"] = a.pairs;
    stats["align_constraints"] = a.selected;
    stats["align_redundant"] = a.redundant;
    stats["aligned_pairs"] = a.applied ? a.selected - a.redundant : 0; // independent constraints imposed
    stats["align_graph_aligned_before"] = a.alignedBefore;
    stats["align_graph_aligned_after"] = a.alignedAfter;
    stats["align_applied"] = a.applied;
    stats["align_solves"] = a.solves;
    stats["align_graph_seconds"] = a.seconds;
    stats["align_dropped"] = {{"aspect", a.droppedAspect},
                              {"feature", a.droppedFeature},
                              {"farther", a.droppedFarther},
                              {"conflict", a.droppedConflict},
                              {"trace", a.traceFailures}};
  }
  if (result.quads && result.quads->filledCells > 0) {
    const auto& filled = result.quads->isFilledQuad;
    result.warnings.push_back("fine quad mesh: " + std::to_string(result.quads->filledCells) +
                              " cells around parametrization defects (branch points off the grid) were filled with " +
                              std::to_string(std::count(filled.begin(), filled.end(), 1)) + " quads");
  }
  if (result.quads && result.quads->filledHoles > 0)
    result.warnings.push_back("fine quad mesh: " + std::to_string(result.quads->filledHoles) +
                              " holes (grid cells cut by a boundary off the grid or around parametrization defects) "
                              "were closed with quads");
  if (result.quads && result.quads->collapsedCells > 0)
    result.warnings.push_back("fine quad mesh: " + std::to_string(result.quads->collapsedCells) +
                              " cells at cones of 90 degrees (quad vertices of valence 1) have no quad; the quads "
                              "around them meet over them");
  if (result.quads && result.quads->droppedCells > 0) {
    const Eigen::VectorXi& tq = result.quads->triangleQuad;
    const long inNone = std::count(tq.data(), tq.data() + tq.size(), -1);
    result.warnings.push_back("fine quad mesh: " + std::to_string(result.quads->droppedCells) + " grid cells around " +
                              std::to_string(result.quads->defectVertices) +
                              " parametrization defects were left as holes (" +
                              (inNone == 0 ? std::string("their triangles are in the quads next to them")
                                           : std::to_string(inNone) + " triangles are in no quad") +
                              ")");
  }
}

/// The stages from `from` (TMesh, Optimize or Fit) to `until` on a result whose earlier stages ran. Records where each
/// stage's warnings start, so that a rerun can drop them.
void runLateStages(LayoutResult& result, const PipelineOptions& options, Stage from, Stage until,
                   nlohmann::ordered_json& seconds, const ProgressCallback& progress) {
  auto& stats = result.stats;
  // Entries of the stages before `from` stay as the earlier run recorded them.
  result.stageWarningStart.resize(int(Stage::Fit) + 1, 0);
  auto warningsStart = [&](Stage st) { result.stageWarningStart[int(st)] = result.warnings.size(); };
  if (int(from) <= int(Stage::TMesh)) warningsStart(Stage::TMesh);
  if (int(from) <= int(Stage::TMesh) && int(until) >= int(Stage::TMesh)) {
    StageTimer timer(seconds, "tmesh");
    result.tmesh = buildInitialTMesh(*result.quads, options.tmesh, progress);
    result.trianglePatches = mapTrianglesToPatches(*result.quads, *result.tmesh);
    timer.stop();
    result.stagesRun.push_back(Stage::TMesh);
    for (const auto& w : result.tmesh->warnings) result.warnings.push_back(w);
    stats["patches"] = result.tmesh->patches.size();
    stats["tmesh_vertices"] = result.tmesh->vertices.size();
    stats["t_joints"] = result.tmesh->stats.tJoints;
    stats["initial_cells"] = result.tmesh->stats.initialCells;
    stats["holes"] = result.tmesh->stats.holes;
    stats["initial_patches"] = result.tmesh->patches.size();
    stats["initial_t_joints"] = result.tmesh->stats.tJoints;
  }

  if (int(from) <= int(Stage::Optimize)) warningsStart(Stage::Optimize);
  if (int(from) <= int(Stage::Optimize) && int(until) >= int(Stage::Optimize)) {
    StageTimer timer(seconds, "optimize");
    OptimizationResult opt;
    try {
      opt = optimizeTMesh(*result.quads, *result.tmesh, options.optimize, progress);
    } catch (const AlgorithmFailure& e) {
      // The initial T-mesh is a valid result: keep it and say why it was not optimized.
      result.warnings.push_back(std::string("T-mesh optimization failed, the initial T-mesh is kept: ") + e.what());
      opt.tmesh = *result.tmesh;
      opt.stats.patchesBefore = opt.stats.patchesAfter = int(opt.tmesh.patches.size());
    }
    result.initialTMesh = std::move(result.tmesh);
    result.tmesh = std::move(opt.tmesh);
    result.optimization = opt.stats;
    result.patchError = std::move(opt.patchError);
    result.trianglePatches = mapTrianglesToPatches(*result.quads, *result.tmesh);
    timer.stop();
    result.stagesRun.push_back(Stage::Optimize);
    const OptimizationStats& os = *result.optimization;
    stats["patches"] = result.tmesh->patches.size();
    stats["tmesh_vertices"] = result.tmesh->vertices.size();
    stats["t_joints"] = result.tmesh->stats.tJoints;
    stats["optimization"] = {{"energy_before", os.energyBefore}, {"energy_after", os.energyAfter},
                             {"refinements", os.refinements},    {"extensions", os.extensions},
                             {"relocations", os.relocations},    {"evaluated", os.evaluated},
                             {"stale", os.stale},                {"rejected", os.rejected},
                             {"max_aspect", os.maxAspect},       {"max_error", os.maxError},
                             {"mean_error", os.meanError},       {"max_patch_area", os.maxPatchArea},
                             {"longest_patch", os.longestPatch}, {"largest_patch", os.largestPatch},
                             {"target_rounds", os.targetRounds}};
  }

  warningsStart(Stage::Fit);
  if (int(until) >= int(Stage::Fit)) {
    StageTimer timer(seconds, "fit");
    try {
      result.fit = fitSurface(*result.quads, *result.tmesh, options.fit, progress);
    } catch (const AlgorithmFailure& e) {
      // The layout stands without the fit: report it instead of losing the patches.
      result.warnings.push_back(std::string("surface fit failed, no fitted surface: ") + e.what());
    }
    timer.stop();
  }
  if (result.fit) {
    result.stagesRun.push_back(Stage::Fit);
    stats["fit_l2"] = result.fit->l2;
    stats["fit_linf"] = result.fit->linf;
    stats["fit_control_points"] = result.fit->controlPoints.rows();
    stats["fit_samples"] = result.fit->samples;
    stats["fit_creases"] = result.fit->creases.size();
  }
}

} // namespace

std::string stageName(Stage stage) { return kStageNames[int(stage)]; }

Stage parseStage(const std::string& name) {
  for (int i = 0; i <= int(Stage::Fit); ++i)
    if (name == kStageNames[i]) return Stage(i);
  throw InvalidInput("unknown stage '" + name + "' (valid: info, field, param, tmesh, optimize, fit)");
}

Stage lastImplementedStage() { return Stage::Fit; }

double peakRssMb() {
  // VmHWM is this process's own peak; getrusage's ru_maxrss is inherited across fork + exec (inside Blender it
  // would report Blender's peak).
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line))
    if (line.rfind("VmHWM:", 0) == 0) return std::stod(line.substr(6)) / 1024.0; // kB
  struct rusage usage {};
  if (getrusage(RUSAGE_SELF, &usage) != 0) return 0;
  return double(usage.ru_maxrss) / 1024.0;
}

namespace {

/// runPipeline's stages; a non-empty `remeshReason` makes it the retry on a remeshed copy (layOutRemeshed), with
/// the finer grids of the parametrization if `finerGrids` (the first layout had none). `mayGiveUpFeatures`: a
/// failed parametrization may end in solveWithoutFeatures (not in the retry of a layout that only left holes).
LayoutResult layOut(const RowMatrixXd& V, const RowMatrixXi& F, const PipelineOptions& options,
                    const RowMatrixXi& userFeatureEdges, const ProgressCallback& progress,
                    const std::string& remeshReason, bool finerGrids = false, bool mayGiveUpFeatures = true);

/// Whether a layout whose parametrization failed or whose fine quads have holes may be tried on a remeshed copy:
/// remesh 'auto', a mesh not remeshed already, and stages after the fine quads asked for.
bool mayRetryRemeshed(const LayoutResult& result, const PipelineOptions& options, Stage until) {
  return options.mesh.remesh == RemeshPolicy::Auto && int(until) > int(Stage::Param) &&
         !(result.refinement && result.refinement->remeshed);
}

/// The last resort of a layout whose parametrization failed (`failure`) or whose fine quads left holes: the whole
/// layout again on an isotropically remeshed copy of the caller's triangles (the attempt chain and the extraction
/// are far more reliable on well-shaped triangles: Blender's n-gon fill, a cone's apex fan). Returns it when it is
/// better (the first failed, or it has fewer holes, then fewer holes closed with quads); otherwise, or when it fails too, nullopt with a warning on
/// `first`, which goes on.
std::optional<LayoutResult> layOutRemeshed(const RowMatrixXd& V, const RowMatrixXi& F, const PipelineOptions& options,
                                           const RowMatrixXi& userFeatureEdges, const ProgressCallback& progress,
                                           const std::string& failure, LayoutResult& first) {
  const auto holesOf = [](const LayoutResult& r) {
    return r.quads ? std::make_pair(r.quads->droppedCells, r.quads->filledHoles) : std::make_pair(0, 0);
  };
  const auto holes = holesOf(first);
  const std::string reason =
      !failure.empty()  ? "the triangles as given gave no fold-free parametrization"
      : holes.first > 0 ? "the triangles as given left " + std::to_string(holes.first) +
                              " grid cells of the fine quad mesh as holes"
                        : "the triangles as given left " + std::to_string(holes.second) +
                              " holes in the fine quad mesh, closed with quads";
  std::string why;
  TMESH_TRACE("remeshed copy: " << reason);
  try {
    // One round of finer grids per mesh: the retry gets them when the first layout, a midpoint-refined coarse mesh,
    // went without (its needles stay needles at every grid); such meshes are small, so they are cheap there.
    const bool firstWithout = first.refinement && first.refinement->levels > 0;
    // A coarse mesh that ran refined is remeshed as fine as it ran (the corpus fox: 622 triangles laid out as 2488;
    // remeshed into 1000 of the input's size, the copy cut its creases and lost 2.9% of the area). Not a mesh of
    // several parts: they ran at the whole mesh's scale, and its tiny parts refined (1024 triangles for a stray one).
    PipelineOptions retryOptions = options;
    if (retryOptions.mesh.remeshEdgeLength == 0 && firstWithout && !first.refinement->remeshed &&
        first.mesh.stats.components == 1)
      retryOptions.mesh.remeshEdgeLength = detail::equilateralEdge(first.mesh, double(first.mesh.numFaces()));
    LayoutResult retry =
        layOut(V, F, retryOptions, userFeatureEdges, progress, reason, firstWithout, !failure.empty());
    const auto retryHoles = holesOf(retry);
    if (!failure.empty() || retryHoles < holes) return retry;
    why = "it left " + std::to_string(retryHoles.first) + " grid cells as holes and closed " +
          std::to_string(retryHoles.second) + " holes with quads";
  } catch (const AlgorithmFailure& e) {
    why = e.what();
  } catch (const InvalidInput& e) {
    why = e.what();
  }
  if (failure.empty())
    first.warnings.push_back(reason + "; a remeshed copy was laid out too and not kept (" + why + ")");
  return std::nullopt;
}

/// A remeshed copy that changes the area by more than this share of it is not the caller's surface.
constexpr double kMaxRemeshedAreaChange = 0.01;

/// After a coarse mesh refined by midpoints failed (`failure`) and was laid out again remeshed (`retry`, nullopt when
/// that failed too): where the copy failed or lost the surface (its area off by more than kMaxRemeshedAreaChange: it
/// cuts the creases of a facetted model, the corpus fox lost 1.4%), the refined chain's best attempt is solved once
/// more on a finer grid (small, so cheap; midpoints keep needles, so no finer grid ran before). Returns the options it
/// ran with when that is clean (result holds its parametrization and quads), with a warning; otherwise nullopt.
std::optional<ParametrizationOptions> solveRefinedOnFinerGrid(LayoutResult& result,
                                                              const std::optional<LayoutResult>& retry,
                                                              const ParametrizationOptions& options, Stage until,
                                                              const ProgressCallback& progress,
                                                              const std::string& failure,
                                                              std::optional<ClosedOverFlips>* lastResort) {
  const double area = result.mesh.stats.area;
  const double change = retry ? std::abs(retry->mesh.stats.area - area) / area : 1.0;
  if (!result.param || change <= kMaxRemeshedAreaChange) return std::nullopt;
  ParametrizationOptions finer = options;
  finer.unitInEdgeLengths *= 0.5;
  if (estimateFineQuads(result.mesh, finer) > kLastResortMaxFineQuads) return std::nullopt;
  TMESH_TRACE("finer grid for the refined triangles: the remeshed copy "
              << (retry ? "changed the area by " + std::to_string(100 * change) + "%" : std::string("failed")));
  try {
    const ParametrizationOptions used =
        runParametrization(result, options, until, progress, FinerGrids{0, false, true}, lastResort);
    std::ostringstream why;
    why << failure << "; a remeshed copy ";
    if (retry)
      why << "changed the surface's area by " << std::setprecision(2) << 100 * change << "% and was not kept";
    else
      why << "failed too";
    why << ": the refined triangles were solved again on a finer grid (unit " << used.unitInEdgeLengths << ")";
    result.warnings.push_back(why.str());
    return used;
  } catch (const AlgorithmFailure&) {
    return std::nullopt;
  }
}

/// The warning for a folded map kept because the param stage's repair spent its budget (maxRepairWork).
std::string repairWorkSpentWarning(double work, const ParametrizationOptions& options) {
  std::ostringstream os;
  os << "parametrization: the flip repair spent its budget (" << std::lround(work)
     << " evaluations of the whole mesh's untangling energy; maxRepairWork " << options.maxRepairWork
     << ") without a fold-free map: the folded map above is kept, and neither features nor ridges are given up";
  return os.str();
}

/// The last resort of a parametrization that failed (`failure`) with features, on a mesh that is not laid out again
/// remeshed (it is the remeshed copy, or it may not be remeshed): the features, the field and the parametrization again
/// on the same triangles with no feature curve (sharp and user-marked edges) and no salient ridge, the field following
/// the smoothed curvature alone, with a warning that says so. The facets of a coarse mesh under Blender's Subdivision
/// Surface bend by 30-90 degrees each: half of a subdivided cone's edges are sharp, and its creases are ridges too; such
/// a net of constraints (or CAD feature curves at the limits of the grid) can leave every attempt folded where the
/// field without them is smooth. Returns the options the parametrization ran with, or nullopt when there was nothing
/// to give up (the caller rethrows `failure`); a failure without them propagates.
std::optional<ParametrizationOptions> solveWithoutFeatures(LayoutResult& result, const PipelineOptions& options,
                                                           Stage until, const ProgressCallback& progress,
                                                           FinerGrids finerGrids, const std::string& failure,
                                                           std::optional<ClosedOverFlips>* lastResort) {
  const size_t curves = result.features ? result.features->featureEdges.size() : 0;
  const auto ridges = result.features ? std::count(result.features->isSalient.begin(),
                                                   result.features->isSalient.end(), 1) : 0;
  if (curves == 0 && ridges == 0) return std::nullopt;
  TMESH_TRACE("without features: " << curves << " feature curve edges, " << ridges << " salient vertices given up");
  FeatureOptions without = options.features;
  without.featureCurves = false;
  without.ridgeThreshold = 0;
  result.features = detectFeatures(result.mesh, without, RowMatrixXi(0, 2), progress);
  result.field = computeCrossField(result.mesh, *result.features, options.field, progress);
  result.warnings.push_back(failure + "; solved again without features (" + std::to_string(curves) +
                            " feature curve edges, " + std::to_string(ridges) +
                            " salient ridge vertices), which no fold-free parametrization followed");
  auto& stats = result.stats;
  stats["dropped_feature_edges"] = curves;
  stats["dropped_salient_vertices"] = ridges;
  stats["feature_edges"] = 0;
  stats["salient_vertices"] = 0;
  stats["singularities"] = result.field->singularities.size();
  stats["index_sum"] = result.field->indexSum;
  return runParametrization(result, options.param, until, progress, finerGrids, lastResort);
}

LayoutResult layOut(const RowMatrixXd& V, const RowMatrixXi& F, const PipelineOptions& options,
                    const RowMatrixXi& userFeatureEdges, const ProgressCallback& progress,
                    const std::string& remeshReason, bool finerGrids, bool mayGiveUpFeatures) {
  const Stage until = options.until ? *options.until : lastImplementedStage();
  TMESH_REQUIRE(int(until) <= int(lastImplementedStage()),
                "stage '" << stageName(until) << "' is not implemented yet (the last implemented stage is '"
                          << stageName(lastImplementedStage()) << "')");
  LayoutResult result;
  nlohmann::ordered_json seconds = nlohmann::ordered_json::object();
  auto& stats = result.stats;
  const auto start = std::chrono::steady_clock::now();

  // Info: validation, repair, statistics.
  reportProgress(progress, "info", 0.0);
  {
    StageTimer timer(seconds, "info");
    result.mesh = buildMesh(V, F, options.mesh);
  }
  result.stagesRun.push_back(Stage::Info);
  result.warnings = result.mesh.warnings;
  const MeshStats& ms = result.mesh.stats;
  stats["vertices"] = ms.vertices;
  stats["triangles"] = ms.triangles;
  stats["edges"] = ms.edges;
  stats["euler_characteristic"] = ms.eulerCharacteristic;
  stats["boundary_loops"] = ms.boundaryLoops;
  stats["components"] = ms.components;
  stats["genus"] = ms.genus;
  stats["sharp_edges"] = ms.sharpEdges;
  reportProgress(progress, "info", 1.0);
  RowMatrixXi userEdges(0, 2);
  if (int(until) >= int(Stage::Field)) {
    userEdges = detail::mapUserEdges(result.mesh, userFeatureEdges, int(V.rows()));
    if (result.mesh.stats.components > 1)
      return layOutComponents(std::move(result), options, userEdges, std::move(seconds), start, progress);
    detail::prepareMesh(result, options.mesh, options.features, userEdges, remeshReason);
    result.warnings = result.mesh.warnings;
    TMESH_TRACE("layout of " << result.mesh.numFaces() << " triangles ("
                             << (result.refinement ? result.refinement->remeshed ? "remeshed" : "refined" : "as given")
                             << (remeshReason.empty() ? "" : ", the retry on a remeshed copy") << ")");
    stats["refinement_levels"] = result.refinement ? result.refinement->levels : 0;
    if (result.refinement && result.refinement->remeshed) stats["remeshed"] = true;
    if (result.refinement) {
      stats["refined_vertices"] = result.mesh.numVertices();
      stats["refined_triangles"] = result.mesh.numFaces();
    }
  }
  if (int(until) >= int(Stage::Param)) checkResolution(result.mesh, options.param); // refuse absurd resolutions

  if (int(until) >= int(Stage::Field)) {
    StageTimer timer(seconds, "field");
    result.features = detectFeatures(result.mesh, options.features, userEdges, progress);
    result.field = computeCrossField(result.mesh, *result.features, options.field, progress);
    timer.stop();
    result.stagesRun.push_back(Stage::Field);
    stats["feature_edges"] = result.features->featureEdges.size();
    stats["low_contrast_sharp_edges"] = result.features->lowContrastSharpEdges;
    stats["salient_vertices"] = std::count(result.features->isSalient.begin(), result.features->isSalient.end(), 1);
    stats["singularities"] = result.field->singularities.size();
    stats["index_sum"] = result.field->indexSum;
  }

  PipelineOptions effective = options; // with the unit the parametrization ran at
  if (int(until) >= int(Stage::Param)) {
    StageTimer timer(seconds, "param");
    const bool mayRetry = mayRetryRemeshed(result, options, until);
    // A coarse mesh refined by midpoints keeps the shapes of its triangles at every level (the needles of an n-gon
    // fill or of a cone's apex fan): a finer grid over them does not help where a remeshed copy does. The remeshed
    // copy of a failed layout is the last resort itself: one attempt chain, no finer grids (perturbed casting: 290 s
    // of them, still folded), unless the first layout had none (`finerGrids`).
    const bool refinedCoarse = result.refinement && result.refinement->levels > 0;
    const FinerGrids grids =
        (mayRetry && refinedCoarse) || (!remeshReason.empty() && !finerGrids) ? FinerGrids{0} : kFinerGrids;
    std::string failure;
    std::optional<ClosedOverFlips> lastResort; // the first flipped map of the fallbacks below with its holes closed
    try {
      try {
        effective.param = runParametrization(result, options.param, until, progress, grids, &lastResort);
      } catch (const AlgorithmFailure& e) {
        // (Not a coarse mesh refined by midpoints: its needles stay needles, and its remeshed copy is the remedy. A
        // spent repair budget does not stand in the way of a remeshed copy either: it starts a budget of its own.)
        const bool littleOut = lastResort && detail::leavesLittleOut(*lastResort, result.mesh);
        const bool spent = lastResort && !mayRetry && detail::spentRepairWork(result, options.param);
        if (lastResort && !refinedCoarse && (littleOut || spent)) {
          effective.param = keepClosedOverFlips(result, std::move(*lastResort));
          if (!littleOut) result.warnings.push_back(repairWorkSpentWarning(result.paramRepairWork, options.param));
          lastResort.reset();
        } else if (mayRetry) {
          failure = e.what();
        } else if (std::optional<ParametrizationOptions> used =
                       mayGiveUpFeatures
                           ? solveWithoutFeatures(result, options, until, progress, grids, e.what(), &lastResort)
                           : std::nullopt) {
          effective.param = *used;
        } else {
          throw;
        }
      }
    } catch (const AlgorithmFailure&) {
      if (!lastResort) throw;
      effective.param = keepClosedOverFlips(result, std::move(*lastResort));
    }
    // Holes closed with quads are no holes, but a coarse mesh refined by midpoints keeps its needles, and a remeshed
    // copy of it (small, so cheap) usually needs no such repair: it is tried then too (Blender's filled circle: 7
    // patches with two holes closed, 2 remeshed).
    if (mayRetry && (!failure.empty() || result.quads->droppedCells > 0 ||
                     (refinedCoarse && result.quads->filledHoles > 0))) {
      timer.stop();
      std::optional<LayoutResult> retry = layOutRemeshed(V, F, options, userFeatureEdges, progress, failure, result);
      if (refinedCoarse && !failure.empty()) {
        if (std::optional<ParametrizationOptions> used =
                solveRefinedOnFinerGrid(result, retry, options.param, until, progress, failure, &lastResort)) {
          effective.param = *used;
          failure.clear();
          retry.reset();
        }
      }
      if (retry) {
        const double before = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count() -
                              retry->stats["seconds"]["total"].get<double>();
        retry->stats["seconds"]["before_remesh"] = before;
        retry->stats["seconds"]["total"] = retry->stats["seconds"]["total"].get<double>() + before;
        return std::move(*retry);
      }
      if (!failure.empty()) {
        if (!lastResort) throw AlgorithmFailure(failure);
        effective.param = keepClosedOverFlips(result, std::move(*lastResort));
      }
    }
    recordParamStats(result);
    timer.stop();
    result.stagesRun.push_back(Stage::Param);
  }

  runAlignment(result, effective, until, seconds, progress);
  runLateStages(result, effective, Stage::TMesh, until, seconds, progress);

  stats["peak_rss_mb"] = peakRssMb();
  seconds["total"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  stats["seconds"] = seconds;
  return result;
}

/// Area of the triangles of (V, F) whose corners are vertices of V (the input before repair).
double triangleArea(const RowMatrixXd& V, const RowMatrixXi& F) {
  double area = 0;
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    bool valid = true;
    for (int k = 0; k < 3; ++k) valid = valid && F(f, k) >= 0 && F(f, k) < V.rows();
    if (!valid) continue;
    const Eigen::Vector3d a = V.row(F(f, 0)), b = V.row(F(f, 1)), c = V.row(F(f, 2));
    area += 0.5 * (b - a).cross(c - a).norm();
  }
  return area;
}

/// `options` with a patch count asked for (optimize.targetPatches) turned into a patch area bound on the whole
/// surface (V, F), so that its loose parts and a remeshed copy share one bound (each part's own area would ask each
/// for the whole count). Without a patch count, `options` as they are (the area is not computed).
PipelineOptions withPatchAreaBound(const PipelineOptions& options, const RowMatrixXd& V, const RowMatrixXi& F) {
  if (options.optimize.targetPatches <= 0) return options;
  PipelineOptions out = options;
  out.optimize = withTargetArea(options.optimize, triangleArea(V, F));
  return out;
}

} // namespace

LayoutResult runPipeline(const RowMatrixXd& V, const RowMatrixXi& F, const PipelineOptions& options,
                         const RowMatrixXi& userFeatureEdges, const ProgressCallback& progress) {
  return layOut(V, F, withPatchAreaBound(options, V, F), userFeatureEdges, progress, {});
}

LayoutResult rerunPipeline(const LayoutResult& previous, const PipelineOptions& options, Stage from,
                           const ProgressCallback& progress) {
  TMESH_REQUIRE(from == Stage::Align || from == Stage::TMesh || from == Stage::Optimize || from == Stage::Fit,
                "a rerun starts at stage 'align', 'tmesh', 'optimize' or 'fit', not '" << stageName(from) << "'");
  const Stage until = options.until ? *options.until : lastImplementedStage();
  TMESH_REQUIRE(int(until) >= int(from), "a rerun from '" << stageName(from) << "' needs until >= it (got '"
                                                          << stageName(until) << "')");
  TMESH_REQUIRE(previous.quads.has_value(), "the earlier result has no fine quad mesh (it did not reach 'align')");
  if (from == Stage::Optimize)
    TMESH_REQUIRE(previous.tmesh || previous.initialTMesh, "the earlier result has no T-mesh to optimize");
  if (from == Stage::Fit) TMESH_REQUIRE(previous.tmesh.has_value(), "the earlier result has no T-mesh to fit");
  if (options.optimize.targetPatches > 0) // resolved on the whole surface, as runPipeline does
    return rerunPipeline(previous, withPatchAreaBound(options, previous.mesh.V, previous.mesh.F), from, progress);
  if (!previous.parts.empty()) return rerunComponents(previous, options, from, progress);
  const auto start = std::chrono::steady_clock::now();
  LayoutResult result;
  result.mesh = previous.mesh;
  result.refinement = previous.refinement;
  result.unitInEdgeLengths = previous.unitInEdgeLengths;
  PipelineOptions effective = options; // the alignment's solve runs at the unit of the first one
  if (previous.unitInEdgeLengths > 0) effective.param.unitInEdgeLengths = previous.unitInEdgeLengths;
  result.features = previous.features;
  result.field = previous.field;
  result.param = previous.param;
  result.quads = previous.quads;
  if (from == Stage::Align) {
    // Back to the first parametrization (the alignment runs again with the new options).
    if (previous.firstParam) result.param = previous.firstParam;
    if (previous.firstQuads) result.quads = previous.firstQuads;
  } else {
    result.alignment = previous.alignment;
    result.firstParam = previous.firstParam;
    result.firstQuads = previous.firstQuads;
  }
  if (from == Stage::Optimize) result.tmesh = previous.initialTMesh ? previous.initialTMesh : previous.tmesh;
  if (from == Stage::Fit) {
    result.tmesh = previous.tmesh;
    result.initialTMesh = previous.initialTMesh;
    result.optimization = previous.optimization;
    result.patchError = previous.patchError;
    result.trianglePatches = previous.trianglePatches;
  }
  for (Stage st : previous.stagesRun)
    if (int(st) < int(from)) result.stagesRun.push_back(st);
  result.stageWarningStart = previous.stageWarningStart;
  // Warnings and stats of the stages kept.
  size_t keep = previous.warnings.size();
  if (int(from) < int(previous.stageWarningStart.size())) keep = previous.stageWarningStart[int(from)];
  result.warnings.assign(previous.warnings.begin(), previous.warnings.begin() + std::min(keep, previous.warnings.size()));
  result.stats = previous.stats;
  std::vector<const char*> drop = {"fit_l2", "fit_linf", "fit_control_points", "fit_samples", "fit_creases",
                                   "peak_rss_mb", "seconds", "rerun_from"};
  if (from != Stage::Fit) drop.push_back("optimization");
  if (int(from) <= int(Stage::TMesh))
    for (const char* k : {"patches", "tmesh_vertices", "t_joints", "initial_cells", "holes", "initial_patches",
                          "initial_t_joints"})
      drop.push_back(k);
  if (from == Stage::Align)
    for (const char* k : kAlignKeys) drop.push_back(k);
  for (const char* k : drop) result.stats.erase(k);
  if (from == Stage::Align) recordParamStats(result); // the first parametrization's again
  nlohmann::ordered_json seconds = nlohmann::ordered_json::object();
  if (previous.stats.contains("seconds"))
    for (Stage st : result.stagesRun) {
      const std::string name = stageName(st);
      if (previous.stats["seconds"].contains(name)) seconds[name] = previous.stats["seconds"][name];
    }
  if (from == Stage::Align) {
    runAlignment(result, effective, until, seconds, progress);
    runLateStages(result, effective, Stage::TMesh, until, seconds, progress);
  } else {
    runLateStages(result, effective, from, until, seconds, progress);
  }
  result.stats["rerun_from"] = stageName(from);
  result.stats["peak_rss_mb"] = peakRssMb();
  double total = 0;
  for (auto it = seconds.begin(); it != seconds.end(); ++it) total += it.value().get<double>();
  seconds["total"] = total; // kept stages as they were timed, plus this rerun's
  seconds["rerun"] = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  result.stats["seconds"] = seconds;
  return result;
}

} // namespace tmesh
