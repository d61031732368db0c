// Singularity alignment (Myles et al. 2010, Section 6): the adjacency graph, the constraints through the cut
// transitions, the constrained solve and its effect on the T-mesh.
#include "test_meshes.h"

#include "tmesh/alignment.h"
#include "tmesh/pipeline.h"

#include <gtest/gtest.h>

#include <cmath>
#include <set>

using namespace tmesh;
using namespace tmesh::testing;

namespace {

/// Up to the fine quads, without the alignment (the graph is found on the first parametrization).
PipelineOptions paramOnly() {
  PipelineOptions o;
  o.until = Stage::Param;
  o.align.enabled = false;
  return o;
}

/// The checks every found graph must pass: each pair's constraint measures its mismatch on the parametrization it
/// was found on (the traced path reproduces the quad grid), the cones are cones, no path was lost.
void expectConsistentGraph(const LayoutResult& r, const SingularityAlignment& al) {
  EXPECT_EQ(al.stats.traceFailures, 0);
  EXPECT_EQ(al.stats.pairs, int(al.pairs.size()));
  std::set<int> cones(r.param->singularVertices.begin(), r.param->singularVertices.end());
  int selected = 0;
  for (const SingularPair& p : al.pairs) {
    EXPECT_TRUE(cones.count(p.from) && cones.count(p.to)) << p.from << " -> " << p.to;
    EXPECT_NE(p.from, p.to);
    EXPECT_GE(p.mismatch, 0);
    EXPECT_GT(p.distance, p.mismatch);
    EXPECT_NEAR(std::abs(evaluateConstraint(*r.param, p.constraint)), p.mismatch, 1e-6) << p.from << " -> " << p.to;
    EXPECT_EQ(p.selected, p.dropped.empty());
    selected += p.selected;
  }
  EXPECT_EQ(selected, al.stats.selected);
}

} // namespace

TEST(Alignment, ConstraintsAreSolvedExactlyAndRedundantOnesCounted) {
  auto [V, F] = icosphere(3);
  LayoutResult r = runPipeline(V, F, paramOnly());
  ASSERT_TRUE(r.quads);
  SingularityAlignment al = findSingularityAlignment(r.mesh, *r.param, *r.quads);
  expectConsistentGraph(r, al);
  // The eight cones of a sphere are adjacent to each other, and the coarse grid leaves some of them misaligned.
  EXPECT_GE(al.stats.cones, 8);
  EXPECT_GT(al.stats.pairs, 0);
  std::vector<ParamConstraint> rows;
  for (const SingularPair& p : al.pairs)
    if (p.mismatch > 0 && rows.empty()) rows.push_back(p.constraint);
  ASSERT_FALSE(rows.empty()) << "no misaligned pair on the icosphere";
  rows.push_back(rows.front()); // the same constraint twice: one is redundant
  Parametrization q = solveWithConstraints(r.mesh, *r.features, *r.field, PipelineOptions{}.param, *r.param, rows);
  EXPECT_EQ(q.extraConstraints, 2);
  EXPECT_EQ(q.redundantConstraints, 1);
  EXPECT_EQ(q.flippedTriangles, 0);
  EXPECT_LT(q.integerResidual, 1e-6);
  EXPECT_NEAR(evaluateConstraint(q, rows.front()), 0.0, 1e-6);
  EXPECT_LT(seamResidual(r.mesh, q), 1e-6);
  EXPECT_EQ(q.isCutEdge, r.param->isCutEdge);
  ASSERT_EQ(q.attempts.size(), 1u);
  EXPECT_EQ(q.attempts[0].name, "constrained");
  // With no constraints the solve repeats the first one exactly.
  Parametrization same = solveWithConstraints(r.mesh, *r.features, *r.field, PipelineOptions{}.param, *r.param, {});
  EXPECT_EQ((same.uv - r.param->uv).cwiseAbs().maxCoeff(), 0.0);
}

TEST(Alignment, BadConstraintsAndOptionsAreInputErrors) {
  auto [V, F] = icosphere(2);
  LayoutResult r = runPipeline(V, F, paramOnly());
  ASSERT_TRUE(r.quads);
  int notCut = -1;
  for (int e = 0; e < r.mesh.numEdges() && notCut < 0; ++e)
    if (!r.param->isCutEdge[e]) notCut = e;
  ASSERT_GE(notCut, 0);
  const ParametrizationOptions po;
  expectInvalid([&] { solveWithConstraints(r.mesh, *r.features, *r.field, po, *r.param, {{{-1, notCut, 0, 1.0}}}); },
                "not an edge of the cut graph");
  expectInvalid([&] { solveWithConstraints(r.mesh, *r.features, *r.field, po, *r.param, {{{0, -1, 2, 1.0}}}); },
                "component");
  expectInvalid([&] { solveWithConstraints(r.mesh, *r.features, *r.field, po, *r.param, {{{1 << 30, -1, 0, 1.0}}}); },
                "out of range");
  AlignmentOptions bad;
  bad.minAspect = 0.5;
  expectInvalid([&] { findSingularityAlignment(r.mesh, *r.param, *r.quads, bad); }, "minAspect");
  PipelineOptions o;
  o.align.maxSolves = 0;
  expectInvalid([&] { runPipeline(V, F, o); }, "maxSolves");
}

TEST(Alignment, AlignedSphereHasFewerTJoints) {
  auto [V, F] = icosphere(3);
  PipelineOptions plain;
  plain.align.enabled = false;
  PipelineOptions aligned; // the default
  LayoutResult a = runPipeline(V, F, plain);
  LayoutResult b = runPipeline(V, F, aligned);
  ASSERT_TRUE(b.alignment);
  EXPECT_FALSE(a.alignment);
  const AlignmentStats& s = b.alignment->stats;
  EXPECT_TRUE(s.applied);
  EXPECT_GE(s.solves, 1);
  EXPECT_GT(s.selected, 0);
  EXPECT_GE(s.alignedAfter, s.selected); // every constraint holds exactly
  EXPECT_GT(s.alignedAfter, s.alignedBefore);
  // The aligned parametrization is as clean as the first: seamless, integral, no flips, cones where they were.
  EXPECT_EQ(b.param->flippedTriangles, 0);
  EXPECT_LT(b.param->integerResidual, 1e-6);
  EXPECT_LT(seamResidual(b.mesh, *b.param), 1e-6);
  EXPECT_EQ(b.param->singularVertices, a.param->singularVertices);
  EXPECT_EQ(b.param->attempts.back().name, "constrained");
  EXPECT_EQ(b.stats["align_applied"], true);
  EXPECT_EQ(b.stats["aligned_pairs"], s.selected - s.redundant);
  EXPECT_GT(s.selected - s.redundant, 0);
  EXPECT_EQ(b.stats["align_graph_aligned_after"], s.alignedAfter);
  EXPECT_TRUE(b.stats["seconds"].contains("align"));
  // Valid T-meshes on both; alignment removes T-joints (near misses become shared lines).
  EXPECT_EQ(validateTMesh(*b.quads, *b.tmesh), "");
  EXPECT_LT(b.tmesh->stats.tJoints, a.tmesh->stats.tJoints);
  EXPECT_LE(b.tmesh->patches.size(), a.tmesh->patches.size());
  // Every selected pair is still a pair of cones on one parametric line of the new parametrization.
  for (const SingularPair& p : b.alignment->pairs)
    if (p.selected) EXPECT_NEAR(evaluateConstraint(*b.param, p.constraint), 0.0, 1e-6);
}

TEST(Alignment, SharedMeshesGiveConsistentGraphs) {
  if (!sharedMeshesAvailable()) GTEST_SKIP() << "../shared/meshes not found";
  // (Whether the alignment applies depends on tie-breaks: fandisk's did in its file's order, not re-indexed.)
  for (const char* name : {"joint.obj", "sculpt.obj"}) {
    SCOPED_TRACE(name);
    Mesh m = loadShared(name);
    LayoutResult r = runPipeline(m.V, m.F, paramOnly());
    ASSERT_TRUE(r.quads);
    SingularityAlignment al = findSingularityAlignment(r.mesh, *r.param, *r.quads);
    expectConsistentGraph(r, al);
    EXPECT_GT(al.stats.selected, 0);
    // Feature-constrained directions are never aligned (the feature iso-line already fixes them).
    EXPECT_GT(al.stats.droppedFeature, 0);
    LayoutResult b = runPipeline(m.V, m.F, PipelineOptions{});
    ASSERT_TRUE(b.alignment && b.alignment->stats.applied);
    EXPECT_EQ(b.param->flippedTriangles, 0);
    EXPECT_EQ(validateTMesh(*b.quads, *b.tmesh), "");
    EXPECT_GE(b.alignment->stats.alignedAfter, b.alignment->stats.selected);
    int holding = 0;
    for (const SingularPair& p : b.alignment->pairs) holding += std::abs(evaluateConstraint(*b.param, p.constraint)) < 0.5;
    EXPECT_EQ(holding, b.alignment->stats.alignedAfter);
  }
}

TEST(Alignment, RerunFromTheAlignStageMatchesAFullRun) {
  auto [V, F] = icosphere(3);
  const LayoutResult first = runPipeline(V, F);
  ASSERT_TRUE(first.alignment && first.alignment->stats.applied);
  ASSERT_TRUE(first.firstParam && first.firstQuads);
  PipelineOptions off;
  off.align.enabled = false;
  PipelineOptions strict;
  strict.align.minAspect = 1000; // only the pairs already aligned qualify: no second solve
  for (const PipelineOptions& other : {off, strict}) {
    const LayoutResult full = runPipeline(V, F, other);
    const LayoutResult again = rerunPipeline(first, other, Stage::Align);
    EXPECT_EQ(again.stats["rerun_from"], "align");
    for (const char* key : {"fine_quads", "initial_patches", "patches", "t_joints", "fit_l2", "stiffening_iterations",
                            "flipped_triangles"})
      EXPECT_EQ(again.stats[key], full.stats[key]) << key;
    EXPECT_EQ(again.stats.contains("align_pairs"), full.stats.contains("align_pairs"));
    if (full.stats.contains("aligned_pairs")) EXPECT_EQ(again.stats["aligned_pairs"], full.stats["aligned_pairs"]);
    EXPECT_EQ(again.stagesRun, full.stagesRun);
    EXPECT_EQ((again.param->uv - full.param->uv).cwiseAbs().maxCoeff(), 0.0);
    for (size_t q = 0; q < again.tmesh->quadPatch.size(); ++q)
      ASSERT_EQ(again.tmesh->quadPatch[q].patch, full.tmesh->quadPatch[q].patch);
    EXPECT_EQ(again.stats["seconds"]["param"], first.stats["seconds"]["param"]); // not solved again
  }
  // Back to the default options from the unaligned result: the same as the first run.
  const LayoutResult plain = runPipeline(V, F, off);
  const LayoutResult back = rerunPipeline(plain, PipelineOptions{}, Stage::Align);
  EXPECT_EQ(back.stats["patches"], first.stats["patches"]);
  EXPECT_EQ(back.stats["aligned_pairs"], first.stats["aligned_pairs"]);
  // A rerun from tmesh keeps the alignment.
  const LayoutResult late = rerunPipeline(first, PipelineOptions{}, Stage::TMesh);
  EXPECT_EQ(late.stats["aligned_pairs"], first.stats["aligned_pairs"]);
  EXPECT_TRUE(late.alignment && late.firstParam);
}
