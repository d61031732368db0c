// The param stage's driver: the attempt chain, finer grids, the fine quads, and the last resort of a folded map
// whose fine quads leave its flipped triangles out (detail/param_stage.h).
#include "detail/param_stage.h"

#include "tmesh/limits.h"

#include "detail/trace.h"

#include <algorithm>
#include <iomanip>
#include <numeric>
#include <sstream>

namespace tmesh::detail {
namespace {

/// The message for a parametrization with flipped or degenerate triangles, naming the first one.
std::string flippedMessage(const Mesh& mesh, const std::vector<int>& flipped) {
  const int first = flipped.front();
  const Eigen::RowVector3d centre =
      (mesh.V.row(mesh.F(first, 0)) + mesh.V.row(mesh.F(first, 1)) + mesh.V.row(mesh.F(first, 2))) / 3.0;
  std::ostringstream os;
  os << "parametrization: " << flipped.size() << " triangles are flipped or degenerate (first: triangle "
     << mesh.faceOrigin[first] << " near (" << centre(0) << ", " << centre(1) << ", " << centre(2)
     << ")); the fine quad mesh needs a fold-free parametrization";
  return os.str();
}

/// The message for a fold-free parametrization whose fine quad mesh has no quad at all (every grid cell is a hole:
/// a needle whose width is below the grid unit, or a surface too small for it), which no later stage can use.
std::string emptyQuadsMessage(const QuadMesh& quads) {
  const std::string cut = quads.droppedCells > 0 ? std::to_string(quads.droppedCells) + " grid cells are cut by it"
                                                 : "it is smaller than one grid cell";
  return "fine quad mesh: the fold-free parametrization holds no whole grid cell (" + cut +
         "); the surface is too narrow for the grid";
}

/// The fine quads of result's flipped map (the extraction leaves its flipped and degenerate triangles out of the grid)
/// when they have quads and every hole around those triangles is closed with quads; nullopt otherwise.
std::optional<ClosedOverFlips> closeOverFlips(const LayoutResult& result, const ParametrizationOptions& used,
                                              const std::string& failure, const ProgressCallback& progress) {
  QuadMesh quads;
  try {
    quads = extractQuadMesh(result.mesh, *result.param, *result.features, progress);
  } catch (const AlgorithmFailure& e) {
    TMESH_TRACE("flipped map's quads: " << e.what());
    return std::nullopt;
  }
  TMESH_TRACE("flipped map's quads: " << quads.maskedTriangles << " triangles left out, " << quads.filledHoles
                                      << " holes closed, " << quads.droppedCells << " cells left as holes");
  if (quads.Q.rows() == 0 || quads.droppedCells > 0) return std::nullopt;
  return ClosedOverFlips{*result.features, *result.field, *result.param, std::move(quads),
                         used,            failure,          result.stats,  result.warnings};
}

/// Keeps `closed` as the last resort of the param stage when there is none yet.
void keepLastResort(std::optional<ClosedOverFlips>* lastResort, std::optional<ClosedOverFlips>& closed) {
  if (lastResort && !*lastResort && closed) *lastResort = std::move(closed);
}

} // namespace

ParametrizationOptions keepClosedOverFlips(LayoutResult& result, ClosedOverFlips closed) {
  TMESH_TRACE("last resort: the flipped map at unit " << closed.used.unitInEdgeLengths << ", "
                                                      << closed.quads.maskedTriangles << " triangles left out");
  result.stats = std::move(closed.stats);
  result.warnings = std::move(closed.warnings);
  std::ostringstream share;
  share << std::setprecision(2) << 100.0 * closed.quads.maskedTriangles / std::max(1, result.mesh.numFaces());
  result.warnings.push_back(closed.failure.substr(0, closed.failure.find("; the fine quad mesh")) + " at a unit of " +
                            std::to_string(closed.used.unitInEdgeLengths) +
                            " mean edge lengths: they are left out of the fine quad mesh (" +
                            std::to_string(closed.quads.maskedTriangles) + " triangles, " + share.str() +
                            "%), and the holes around them are closed with quads");
  result.features = std::move(closed.features);
  result.field = std::move(closed.field);
  result.param = std::move(closed.param);
  result.quads = std::move(closed.quads);
  result.unitInEdgeLengths = closed.used.unitInEdgeLengths;
  result.stats["unit_in_edge_lengths"] = closed.used.unitInEdgeLengths;
  return closed.used;
}

bool leavesLittleOut(const ClosedOverFlips& closed, const Mesh& mesh) {
  return closed.quads.maskedTriangles <= kMaxLeftOutShare * mesh.numFaces();
}

bool spentRepairWork(const LayoutResult& result, const ParametrizationOptions& options) {
  return options.maxRepairWork > 0 && result.paramRepairWork > options.maxRepairWork;
}

ParametrizationOptions runParametrization(LayoutResult& result, const ParametrizationOptions& options, Stage until,
                                          const ProgressCallback& progress, FinerGrids finerGrids,
                                          std::optional<ClosedOverFlips>* lastResort) {
  ParametrizationOptions used = options;
  bool chained = finerGrids.fromPrevious && result.param; // result.param is this call's chain (or a finer grid of it)
  if (chained) used.unitInEdgeLengths *= 0.5;
  std::optional<ClosedOverFlips> closed; // the first flipped map whose fine quads close over its flips
  for (int halving = 0;; ++halving) {
    std::string failure;
    // With a folded map in hand whose fine quads leave out little, or once the repair's budget is spent (the early
    // last resort of the caller), a finer grid is the chain's best attempt solved once more, not the whole chain
    // again, and the last finer grid.
    const bool keptEarly = closed && (leavesLittleOut(*closed, result.mesh) || spentRepairWork(result, options));
    try {
      // A finer grid repeats the chain's best attempt first (the continuous map of a cone placement is the same at
      // every unit; the finer grid is for its rounding), the whole chain only where that is not fold-free.
      result.param = chained ? solveAgainOnFinerGrid(result.mesh, *result.features, *result.field, used,
                                                     *result.param, progress, finerGrids.wholeChain && !keptEarly)
                             : computeParametrization(result.mesh, *result.features, *result.field, used, progress);
      chained = true;
      result.paramRepairWork += result.param->repairWork;
      const std::vector<int> flipped = flippedTriangles(result.mesh, result.param->uv);
      if (flipped.empty()) {
        result.quads = extractQuadMesh(result.mesh, *result.param, *result.features, progress);
        if (result.quads->Q.rows() > 0) break;
        failure = emptyQuadsMessage(*result.quads);
      } else {
        failure = flippedMessage(result.mesh, flipped);
        if (lastResort && !*lastResort && !closed && int(until) > int(Stage::Param))
          closed = closeOverFlips(result, used, failure, progress);
      }
    } catch (const AlgorithmFailure& e) {
      failure = e.what();
    }
    result.quads.reset();
    ParametrizationOptions finer = used;
    finer.unitInEdgeLengths *= 0.5;
    if (keptEarly && chained && !leavesLittleOut(*closed, result.mesh))
      TMESH_TRACE("repair work " << result.paramRepairWork << " of " << options.maxRepairWork
                                 << " spent: no further finer grid");
    const bool fits = int(until) > int(Stage::Param) && halving < finerGrids.halvings && !(keptEarly && chained) &&
                      estimateFineQuads(result.mesh, finer) <= kLastResortMaxFineQuads;
    if (!fits) {
      keepLastResort(lastResort, closed);
      if (int(until) > int(Stage::Param) || !result.param) throw AlgorithmFailure(failure);
      result.warnings.push_back(failure + ": no quads extracted");
      break;
    }
    TMESH_TRACE("finer grid: unit " << used.unitInEdgeLengths << " -> " << finer.unitInEdgeLengths << " (" << failure
                                    << ")");
    result.warnings.push_back(failure + " at a unit of " + std::to_string(used.unitInEdgeLengths) +
                              " mean edge lengths; solved again on a finer grid (unit " +
                              std::to_string(finer.unitInEdgeLengths) + ", four times the fine quads)");
    used = finer;
  }
  result.unitInEdgeLengths = used.unitInEdgeLengths;
  result.stats["unit_in_edge_lengths"] = used.unitInEdgeLengths;
  return used;
}

void recordParamStats(LayoutResult& result) {
  auto& stats = result.stats;
  const Parametrization& param = *result.param;
  stats["flipped_triangles"] = param.flippedTriangles;
  stats["stiffening_iterations"] = param.stiffeningIterations;
  const auto& it = param.iterationSeconds;
  if (!it.empty()) stats["seconds_per_iteration"] = std::accumulate(it.begin(), it.end(), 0.0) / double(it.size());
  stats["stiffening_bad_triangles"] = param.iterationBadTriangles;
  stats["seam_residual"] = seamResidual(result.mesh, param);
  stats["param_fold_vertices"] = param.angleDefectVertices;
  stats["param_snapped_vertices"] = param.snappedBranchVertices;
  stats["param_singularities"] = param.singularVertices.size();
  stats["singularity_merges"] = param.singularityMerges.size();
  stats["released_feature_edges"] = param.releasedFeatureEdges;
  stats["cones_moved_onto_features"] = param.conesMovedOntoFeatures;
  stats["feature_cone_moves"] = param.featureConeMoves.size();
  stats["fold_moves"] = param.foldMoves;
  stats["unfolded_cones"] = param.unfoldedCones;
  nlohmann::ordered_json attempts = nlohmann::ordered_json::array();
  for (const ParametrizationAttempt& a : param.attempts)
    attempts.push_back({{"name", a.name},
                        {"passes", a.passes},
                        {"continuous_flips", a.continuousFlips},
                        {"flips_after_rounding", a.flipsAfterRounding},
                        {"stiffening_iterations", a.stiffeningIterations},
                        {"stiffening_bad_triangles", a.iterationBadTriangles},
                        {"repaired_at_plateau", a.repairedAtPlateau},
                        {"flips_before_repair", a.flipsBeforeRepair},
                        {"flipped_triangles", a.flippedTriangles},
                        {"degenerate_triangles", a.degenerateTriangles},
                        {"fold_vertices", a.angleDefectVertices},
                        {"seconds", a.seconds},
                        {"repair_work", a.repairWork},
                        {"speculative", a.speculative}});
  stats["param_attempts"] = attempts;
  stats["param_repair_work"] = result.paramRepairWork;
  if (!result.quads) return;
  stats["fine_quads"] = result.quads->Q.rows();
  stats["quad_singularities"] = result.quads->singularVertices.size();
  stats["quad_dropped_cells"] = result.quads->droppedCells;
  stats["quad_filled_cells"] = result.quads->filledCells;
  stats["quad_filled_holes"] = result.quads->filledHoles;
  stats["quad_collapsed_cells"] = result.quads->collapsedCells;
  stats["quad_defect_vertices"] = result.quads->defectVertices;
  stats["quad_masked_triangles"] = result.quads->maskedTriangles;
}


} // namespace tmesh::detail
