#pragma once
/// The param stage's driver (param_stage.cpp): the attempt chain, its finer grids, the fine quads, and the last
/// resort of a folded map whose fine quads leave its flipped triangles out. Used by pipeline.cpp's layOut, which adds
/// the other fallbacks (a remeshed copy, no features) around it. docs/parametrization.md, "Last resort: a finer grid"
/// and "Last resort: flipped triangles left out".

#include "tmesh/pipeline.h"

#include <optional>
#include <string>
#include <vector>

namespace tmesh::detail {

/// How often the param stage may halve the unit after a folded map (at most `halvings` times), and whether a finer
/// grid may run the whole chain again or only its best attempt. `fromPrevious`: result.param is a chain's best
/// attempt at the options' unit that ended flipped, and the first solve is it on the finer grid.
struct FinerGrids {
  int halvings = 2;
  bool wholeChain = true;
  bool fromPrevious = false;
};
constexpr FinerGrids kFinerGrids{};
/// A finer grid runs only while its estimated fine quads stay below this (the chain's solves take seconds, not
/// minutes: fandisk has 5k fine quads, joint 20k).
constexpr double kLastResortMaxFineQuads = 1e5;

/// The last resort of the param stage: a flipped map whose fine quads leave its flipped (and degenerate) triangles out
/// of the grid and close every hole around them with quads, with what it ran on. The first one the stage's fallbacks
/// met is kept when all of them fail (keepClosedOverFlips).
struct ClosedOverFlips {
  Features features;
  CrossField field;
  Parametrization param;
  QuadMesh quads;
  ParametrizationOptions used;
  std::string failure;
  nlohmann::ordered_json stats; // result's stats and warnings then (a fallback without features changes them)
  std::vector<std::string> warnings;
};

/// The param stage: the parametrization and its fine quads. When the attempt chain ends without a fold-free map (or
/// fails) and later stages need the quads, the unit is halved (four times the fine quads) and the chain's best attempt
/// solved again (the whole chain too, per `finerGrids`), with a warning, at most `finerGrids.halvings` times and while
/// the estimate stays below kLastResortMaxFineQuads; once a folded map that leaves out little is in hand, or the
/// repair's budget is spent with one in hand (spentRepairWork), the finer grid is that one attempt, and the last.
/// Adds every solve's repair work to result.paramRepairWork. Returns the options the final parametrization ran with
/// (the later solves use them too). Throws AlgorithmFailure when no map is fold-free; the first folded map whose fine
/// quads close over its flips is then kept in `lastResort` (when given and still empty).
ParametrizationOptions runParametrization(LayoutResult& result, const ParametrizationOptions& options, Stage until,
                                          const ProgressCallback& progress, FinerGrids finerGrids = kFinerGrids,
                                          std::optional<ClosedOverFlips>* lastResort = nullptr);

/// A folded map whose fine quads leave out at most this share of the triangles is kept before the other fallbacks
/// run (except on a coarse mesh refined by midpoints, whose remeshed copy is the remedy): a remeshed copy replaces every triangle of the caller's mesh and the solve without features loses the
/// alignment everywhere, where such a map loses it only in the holes around those triangles. Measured shares: the
/// corpus hippo 0.0045% (2 of 44 528), tray_bottom 0.22% (51 of 23 226); Blender's cone with its apex fan 25% and the
/// subdivided cone 33%, which the remeshed copy and the solve without features lay out cleanly.
constexpr double kMaxLeftOutShare = 0.01;
bool leavesLittleOut(const ClosedOverFlips& closed, const Mesh& mesh);

/// Whether the param stage's repair has spent options.maxRepairWork (result.paramRepairWork).
bool spentRepairWork(const LayoutResult& result, const ParametrizationOptions& options);

/// The param stage's last resort: result gets the flipped map of `closed` and its fine quads (and the features,
/// field, stats and warnings it ran with), with a warning. Returns the options it ran with.
ParametrizationOptions keepClosedOverFlips(LayoutResult& result, ClosedOverFlips closed);

/// The stats of the parametrization and the fine quads (param stage; again after an applied alignment).
void recordParamStats(LayoutResult& result);

} // namespace tmesh::detail
