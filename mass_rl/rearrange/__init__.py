"""Map disagreement: what changed between the walkthrough and the unshuffle map.

Per class, 3D connected components of the voxel map are instances
(:mod:`~mass_rl.rearrange.instances`); the Hungarian algorithm pairs them
across the two maps on appearance (:mod:`~mass_rl.rearrange.matching`: mean colour,
or image features, :mod:`~mass_rl.rearrange.features`);
pairs that moved, and openables whose voxels show a changed openness
(:mod:`~mass_rl.rearrange.openness`), both backed by what one map saw of
the other's voxels (:mod:`~mass_rl.rearrange.evidence`), are the disagreements
(:mod:`~mass_rl.rearrange.disagreement`), scored against the ground truth by
precision and recall (:mod:`~mass_rl.rearrange.scoring`); the rearrangement
policy puts them back (:mod:`~mass_rl.rearrange.policy`).

Example: :class:`MapDisagreementDetector` compares two small hand-made maps;
:class:`DisagreementScorer` scores what it found against the ground truth.
"""

from mass_rl.rearrange.disagreement import (
    Detection,
    Disagreement,
    DisagreementKind,
    MapDisagreementDetector,
)
from mass_rl.rearrange.evidence import contradicted_voxels
from mass_rl.rearrange.features import FeatureDistance, FeatureMemory, SegmenterFeatures
from mass_rl.rearrange.instances import (
    DEFAULT_CLASSES,
    Instance,
    InstanceExtractor,
    MapInstances,
    instances_from_voxels,
    voxel_keys,
)
from mass_rl.rearrange.matching import (
    AppearanceCost,
    ColorDistance,
    InstanceMatcher,
    Match,
    MatchResult,
    Unmatched,
    UnmatchedReason,
    gated_assignment,
)
from mass_rl.rearrange.openness import OpennessEvidence, OpennessRule
from mass_rl.rearrange.policy import RearrangementOutcome, RearrangementPolicy, conflict_free_order
from mass_rl.rearrange.scoring import DisagreementScorer, GroundTruthChange, GroundTruthOpenable

__all__ = [
    "DEFAULT_CLASSES",
    "AppearanceCost",
    "ColorDistance",
    "Detection",
    "Disagreement",
    "DisagreementKind",
    "DisagreementScorer",
    "FeatureDistance",
    "FeatureMemory",
    "GroundTruthChange",
    "GroundTruthOpenable",
    "Instance",
    "InstanceExtractor",
    "InstanceMatcher",
    "MapDisagreementDetector",
    "MapInstances",
    "Match",
    "MatchResult",
    "OpennessEvidence",
    "OpennessRule",
    "RearrangementOutcome",
    "RearrangementPolicy",
    "SegmenterFeatures",
    "Unmatched",
    "UnmatchedReason",
    "contradicted_voxels",
    "conflict_free_order",
    "gated_assignment",
    "instances_from_voxels",
    "voxel_keys",
]
