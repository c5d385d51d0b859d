"""The voxel semantic map as a torchrl observation ``Transform``.

:class:`SemanticMapTransform` keeps, per env of the batch, one
:class:`~mass_rl.mapping.SemanticVoxelMap` per phase, fuses every frame into
the map of the frame's phase, and writes that map's top-down view under
``("map", "top_down")``. It reads its inputs by configurable keys, so any
env that gives depth, intrinsics and a pose (and per-pixel classes) can use it.

The output is float32 over all classes by default (66 x 64 x 64: 1,081,344
bytes a frame, 2.2 GB for a 2048-frame rollout). ``top_down_dtype`` and
``top_down_classes`` make it compact for storing rollouts;
:data:`COMPACT_TOP_DOWN_CLASSES` is the channel preset of the PPO baseline.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import torch
from tensordict import TensorDictBase
from tensordict.utils import NestedKey
from torchrl.data import Bounded, Composite
from torchrl.envs.transforms import Transform

from envs.classes import CLASS_INDEX, CLASSES, OPENABLE_TYPES, PICKUPABLE_TYPES
from mass_rl.cpu import intra_op_threads
from mass_rl.mapping import SemanticVoxelMap

__all__ = [
    "COMPACT_TOP_DOWN_CLASSES",
    "PHASE_NAMES",
    "PIXEL_CENTERS",
    "TOP_DOWN_DTYPES",
    "SemanticMapTransform",
    "ground_truth_map_transform",
]

PHASE_NAMES = ("walkthrough", "unshuffle")

# The output dtypes by name. uint8 holds round(p * 255): probability p = value / 255.
TOP_DOWN_DTYPES: dict[str, torch.dtype] = {
    "float32": torch.float32,
    "float16": torch.float16,
    "uint8": torch.uint8,
}
UINT8_SCALE = 255.0

# Where ``K`` puts pixel (u, v)'s centre. "integer": at (u, v), the project's convention
# (a centred camera has cx = (W - 1) / 2). "half_integer": at (u + 0.5, v + 0.5), the image
# corner being the origin (cx = W / 2), as many graphics pipelines and calibration files
# write K; the Transform then shifts cx and cy by -0.5 before mapping. The value is what
# K's principal point loses to reach the project's convention.
PIXEL_CENTERS: dict[str, float] = {"integer": 0.0, "half_integer": 0.5}

# The classes that matter to the rearrangement policy: "structure" (the walls; the floor
# layer lies below the top-down's height band, and the map has no free-space class), then
# the openable and the pickupable types, in ``envs.CLASSES`` order. The 18 furniture
# channels are left out. 48 channels: with ``top_down_dtype="uint8"`` a 64 x 64 top-down is
# 48 * 64 * 64 = 196,608 bytes a frame (0.40 GB for 2048 frames, against 2.2 GB for the
# default float32 over all 66 classes); float16 would take twice that, 0.81 GB.
COMPACT_TOP_DOWN_CLASSES: tuple[str, ...] = ("structure", *OPENABLE_TYPES, *PICKUPABLE_TYPES)


class SemanticMapTransform(Transform):
    """Build a semantic voxel map per env and phase from RGB-D frames.

    At every step each env's frame is fused (paper Eq. 1) into the map of its
    phase (``phase_key``); the walkthrough map survives the switch to the
    unshuffle, and a reset clears both maps of the envs it resets (only
    those: partial resets in batched envs leave the others alone). The
    transform writes, per env, the current phase's top-down map
    ``(C, X, Y)`` under ``(out_key, "top_down")`` and, with
    ``both_phases=True``, each phase's under ``(out_key, "walkthrough")``
    and ``(out_key, "unshuffle")``. Planners reach the 3D maps with
    :meth:`voxel_map`.

    The outputs can be compact (``top_down_dtype``, ``top_down_classes``):
    the maps are kept in float32 over all classes as always, and only the
    written copy keeps the chosen channels and is cast, so the compact output
    is the default one, channel-selected and rounded. uint8 holds
    ``round(p * 255)`` (round half to even, as :func:`torch.round`): read
    ``value / 255`` as the probability, within ``1 / 510``.

    The top-down maps are kept, not recomputed: each frame marks the voxel
    columns it touched (:meth:`~mass_rl.mapping.SemanticVoxelMap.touched_columns`,
    carving's decayed and deleted voxels included), and when the output is
    written only the cells holding a marked column are recomputed, with
    ``top_down(cells=...)``: the same max over the same voxels as a full
    ``top_down``, so the output equals it bit for bit.

    Outside a ``TransformedEnv``, :meth:`clear` and :meth:`fuse` drive it one
    frame at a time: this is how :class:`~mass_rl.agent.MassAgent` keeps its maps
    over the numpy simulator, so the agent's maps and the env's are made by the
    same code. Nothing is written then, and no top-down cell is recomputed.

    The per-step work runs at ``threads`` intra-op threads whatever the caller's
    torch setting (restored afterwards): its tensors are small, and at two threads
    on a loaded 2-core machine a top-down took 316 ms against 15-18 ms at one
    (``benchmarks/map_update.py`` measures ``transform_fps`` at the default count).

    ``K`` must put pixel ``(u, v)``'s centre at ``(u, v)`` (a centred camera has
    ``cx = (W - 1) / 2``; see :mod:`mass_rl.mapping.projection`). For a ``K`` with
    centres at ``(u + 0.5, v + 0.5)`` (``cx = W / 2``) set
    ``pixel_centers="half_integer"``: read with the wrong convention, 2-8% of the
    voxels land one layer off. A frame whose points all fall outside the map's grid
    (a pose not relative to the episode start, a grid too small) warns once.

    Args:
        depth_key: keyword-only; planar depth ``(H, W)``, metres.
        intrinsics_key: keyword-only; the 3x3 ``K``.
        pose_key: keyword-only; ``(x, y, z, yaw, pitch)`` relative to the episode start.
        phase_key: keyword-only; the phase index (0 walkthrough, 1 unshuffle);
            ``None`` for single-phase envs (everything goes to phase 0).
        rgb_key: keyword-only; uint8 ``(H, W, 3)`` colour for the voxels'
            mean colour, or ``None``.
        class_index_key: keyword-only; integer class per pixel ``(H, W)``
            (-1: none), or ``None`` when ``class_probs_key`` is given.
        confidence_key: keyword-only; the probability of ``class_index_key``'s
            class ``(H, W)``; ``None`` means confidence 1.
        class_probs_key: keyword-only; per-pixel class probabilities ``(H, W, C)``.
        out_key: keyword-only; where the outputs go (default ``"map"``).
        cell_size: keyword-only; top-down cell edge, metres (default 0.25, the
            navigation lattice).
        z_range: keyword-only; the height band of the top-down max (default:
            above the floor layer, below the ceiling).
        both_phases: keyword-only; also write both phases' top-down maps.
        map_options: keyword-only; options of every
            :class:`~mass_rl.mapping.SemanticVoxelMap` (``grid``,
            ``num_classes``, ``detection_threshold``, ``carve_free_space``, ...).
        top_down_dtype: keyword-only; the outputs' dtype, one of
            :data:`TOP_DOWN_DTYPES`: ``"float32"`` (default), ``"float16"``
            (round to nearest) or ``"uint8"`` (``round(p * 255)``, bounds 0..255);
            the matching ``torch.dtype`` is accepted too.
        top_down_classes: keyword-only; names from ``envs.CLASSES`` of the class
            channels to output, in this order (e.g. :data:`COMPACT_TOP_DOWN_CLASSES`);
            ``None`` (default): every class, channel ``c`` being ``envs.CLASSES[c]``.
            Needs maps of ``len(envs.CLASSES)`` classes (the default ``num_classes``).
        pixel_centers: keyword-only; the convention of ``K``, one of
            :data:`PIXEL_CENTERS`: ``"integer"`` (default, the project's) or
            ``"half_integer"``.
        threads: keyword-only; torch intra-op threads of the per-step work (default 1).
        write_observations: keyword-only; write the top-down maps into every step's
            observation (default). ``False`` keeps and fuses the maps but adds no
            observation: a caller reads a map with :meth:`top_down` when it needs one,
            and its cells are brought up to date only then (the high-level search env
            reads one map every tens of steps).

    Raises:
        ValueError: when the class inputs are missing or doubly given, for an
            unknown ``top_down_dtype``, class name or ``pixel_centers`` (the message
            lists the valid ones), for repeated or no class names, for
            ``top_down_classes`` with a ``num_classes`` other than
            ``len(envs.CLASSES)``, or for fewer than one thread.
        TypeError: when ``top_down_classes`` is a single string, not a sequence of names.

    Examples:
        >>> from torchrl.envs import TransformedEnv
        >>> from envs import RearrangeEnv
        >>> env = TransformedEnv(
        ...     RearrangeEnv(width=64, height=64, privileged=True), ground_truth_map_transform()
        ... )
        >>> env.rollout(3)["next", "map", "top_down"].shape
        torch.Size([3, 66, 64, 64])

        The PPO baseline's compact map, 192 KiB a frame:

        >>> compact = ground_truth_map_transform(
        ...     top_down_dtype="uint8", top_down_classes=COMPACT_TOP_DOWN_CLASSES
        ... )
        >>> compact.top_down_shape, compact.top_down_dtype, compact.top_down_nbytes
        ((48, 64, 64), torch.uint8, 196608)
    """

    def __init__(
        self,
        *,
        depth_key: NestedKey = "depth",
        intrinsics_key: NestedKey = "intrinsics",
        pose_key: NestedKey = "pose",
        phase_key: NestedKey | None = "phase",
        rgb_key: NestedKey | None = "rgb",
        class_index_key: NestedKey | None = "class_index",
        confidence_key: NestedKey | None = None,
        class_probs_key: NestedKey | None = None,
        out_key: NestedKey = "map",
        cell_size: float = 0.25,
        z_range: tuple[float, float] = (0.025, 2.5),
        both_phases: bool = False,
        map_options: Mapping[str, Any] | None = None,
        top_down_dtype: str | torch.dtype = "float32",
        top_down_classes: Sequence[str] | None = None,
        pixel_centers: str = "integer",
        threads: int = 1,
        write_observations: bool = True,
    ):
        # The output options first: they need no map, and a typo should fail before any work.
        dtype, classes = _checked_dtype(top_down_dtype), _checked_classes(top_down_classes)
        if (class_index_key is None) == (class_probs_key is None):
            raise ValueError(
                "give exactly one of class_index_key (with an optional confidence_key) and "
                f"class_probs_key; got {class_index_key!r} and {class_probs_key!r}"
            )
        if confidence_key is not None and class_index_key is None:
            raise ValueError("confidence_key goes with class_index_key, not class_probs_key")
        if pixel_centers not in PIXEL_CENTERS:
            raise ValueError(
                f"pixel_centers must be one of {', '.join(map(repr, PIXEL_CENTERS))}, "
                f"got {pixel_centers!r}"
            )
        if int(threads) < 1:
            raise ValueError(f"threads must be at least 1, got {threads!r}")
        self._inputs = {
            "depth": depth_key,
            "intrinsics": intrinsics_key,
            "pose": pose_key,
            "phase": phase_key,
            "rgb": rgb_key,
            "class_index": class_index_key,
            "confidence": confidence_key,
            "class_probs": class_probs_key,
        }
        out = _as_tuple(out_key)
        names = ("top_down", *(PHASE_NAMES if both_phases else ()))
        self.write_observations = bool(write_observations)
        super().__init__(
            in_keys=[key for key in self._inputs.values() if key is not None],
            out_keys=[(*out, name) for name in names] if self.write_observations else [],
        )
        self.map_options = dict(map_options or {})
        self.cell_size = float(cell_size)
        self.z_range = tuple(z_range)
        self.both_phases = bool(both_phases)
        self.top_down_dtype = dtype
        self.top_down_classes = classes
        self.pixel_centers = pixel_centers
        self.threads = int(threads)
        self._warned_outside_grid = False
        probe = self._new_map()  # validates the options and gives the output shape
        self._top_down_shape = tuple(self._top_down(probe).shape)
        # The output channels: None for all of them (a plain copy, the default's old path).
        self._channels: torch.Tensor | None = None
        if self.top_down_classes is not None:
            if probe.num_classes != len(CLASSES):
                raise ValueError(
                    "top_down_classes names classes of envs.CLASSES, so the maps need "
                    f"num_classes={len(CLASSES)}; got num_classes={probe.num_classes}"
                )
            indices = [CLASS_INDEX[name] for name in self.top_down_classes]
            self._channels = torch.tensor(indices, dtype=torch.int64)
        channels = self._top_down_shape[0] if self._channels is None else len(self._channels)
        self._out_shape = (channels, *self._top_down_shape[1:])
        self._maps: list[list[SemanticVoxelMap]] = []
        # Per env: each phase's top-down map, kept up to date cell by cell when written, the
        # voxel columns the frames since have touched, and the phase of its last
        # frame (whose map is the "top_down" output).
        self._plans: list[list[torch.Tensor]] = []
        self._stale: list[list[torch.Tensor]] = []
        self._phases: list[int] = []

    # -- access for planners ---------------------------------------------------------------------
    @property
    def top_down_shape(self) -> tuple[int, int, int]:
        """One env's output ``(C_out, X, Y)``: ``C_out`` is ``len(top_down_classes)`` if given."""
        return self._out_shape

    @property
    def top_down_nbytes(self) -> int:
        """Bytes of one env's output per frame and output key (``both_phases`` writes three)."""
        return math.prod(self._out_shape) * self.top_down_dtype.itemsize

    @property
    def num_envs(self) -> int:
        """Envs whose maps this transform holds (the batch, flattened)."""
        return len(self._maps)

    def voxel_map(self, env_index: int = 0, phase: int = 0) -> SemanticVoxelMap:
        """The 3D map of one env (flat index into the batch) and phase.

        Read it, do not update it: the transform's top-down outputs follow the
        map through the updates it makes itself.

        Raises:
            IndexError: before the first reset, or for an env or phase out of range.
        """
        if not 0 <= env_index < len(self._maps):
            raise IndexError(f"env_index {env_index} is outside the {len(self._maps)} maps held")
        if not 0 <= phase < len(PHASE_NAMES):
            raise IndexError(f"phase must be 0 (walkthrough) or 1 (unshuffle), got {phase}")
        return self._maps[env_index][phase]

    def top_down(self, env_index: int = 0, phase: int | None = None) -> torch.Tensor:
        """One env's top-down map now, as the observation would hold it.

        Args:
            env_index: the env (flat index into the batch).
            phase: 0 or 1; ``None`` (default): the phase of the env's last frame
                (the ``"top_down"`` output).

        Returns:
            A new ``(C_out, X, Y)`` tensor of ``top_down_dtype`` over
            ``top_down_classes``.

        Raises:
            IndexError: before the first reset, or for an env or phase out of range.
        """
        self.voxel_map(env_index, 0 if phase is None else phase)  # checks both
        if phase is None:
            phase = self._phases[env_index]
        return self._output([self._plan(env_index, phase)])[0]

    # -- outside a TransformedEnv ----------------------------------------------------------------
    def clear(self, env_index: int = 0) -> None:
        """Empty one env's maps (both phases): a new episode, for a caller that drives
        the transform itself with :meth:`fuse`.

        Args:
            env_index: the env (flat index into the batch; the maps of a single env
                are created on first use).

        Raises:
            IndexError: for an env out of range.
        """
        if not self._maps:
            self._ensure_envs(1)
        self.voxel_map(env_index)  # checks the index
        for vmap, plan, stale in zip(
            self._maps[env_index], self._plans[env_index], self._stale[env_index], strict=True
        ):
            vmap.clear()
            plan.zero_()  # the top-down map of an empty map
            stale.zero_()

    def fuse(self, frame: TensorDictBase, env_index: int = 0) -> None:
        """Fuse one env's frame into its phase's map, as a step of the env would.

        Args:
            frame: an unbatched tensordict with this transform's ``in_keys``.
            env_index: the env (flat index into the batch).

        Raises:
            IndexError: before :meth:`clear` or the first reset, or for an env out of range.
            KeyError: for a missing input key.

        Examples:
            >>> from tensordict import TensorDict
            >>> transform = SemanticMapTransform(rgb_key=None, phase_key=None)
            >>> transform.clear()
            >>> k = torch.tensor([[32.0, 0, 31.5], [0, 32, 31.5], [0, 0, 1]])
            >>> frame = TensorDict(depth=torch.full((64, 64), 2.0), intrinsics=k,
            ...                    pose=torch.tensor([0.0, 0, 1.5, 0, 0]),
            ...                    class_index=torch.ones(64, 64, dtype=torch.int64))
            >>> transform.fuse(frame)
            >>> transform.voxel_map().num_voxels > 0
            True
        """
        self.voxel_map(env_index)  # checks the index
        with intra_op_threads(self.threads):
            self._fuse(env_index, frame)

    # -- torchrl hooks ---------------------------------------------------------------------------
    def _call(self, next_tensordict: TensorDictBase) -> TensorDictBase:
        frames = _frames(next_tensordict)
        self._ensure_envs(len(frames))
        with intra_op_threads(self.threads):
            for index, frame in enumerate(frames):
                self._fuse(index, frame)
            return self._write(next_tensordict) if self.write_observations else next_tensordict

    def _reset(
        self, tensordict: TensorDictBase | None, tensordict_reset: TensorDictBase
    ) -> TensorDictBase:
        frames = _frames(tensordict_reset)
        n = len(frames)
        self._ensure_envs(n)
        reset = None if tensordict is None else tensordict.get("_reset", None)
        mask = torch.ones(n, dtype=torch.bool) if reset is None else reset.reshape(n, -1).any(-1)
        with intra_op_threads(self.threads):
            for index in mask.nonzero().flatten().tolist():
                self.clear(index)
                self._fuse(index, frames[index])
            return self._write(tensordict_reset) if self.write_observations else tensordict_reset

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        self._check_inputs(observation_spec)
        if not self.write_observations:
            return observation_spec
        batch = observation_spec.shape
        high = UINT8_SCALE if self.top_down_dtype == torch.uint8 else 1.0
        spec = Bounded(0.0, high, (*batch, *self._out_shape), dtype=self.top_down_dtype)
        for key in self.out_keys:
            observation_spec[key] = spec.clone()
        return observation_spec

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        raise RuntimeError(
            "SemanticMapTransform is stateful (it accumulates maps over an episode); use it "
            "inside a TransformedEnv, not on stored data"
        )

    # -- internals -------------------------------------------------------------------------------
    def _check_inputs(self, observation_spec: Composite) -> None:
        """Every input key must be in the env's observations: name a missing one and its option.

        Checked when the env's specs are first built, so a wrong key fails at once
        instead of leaving the map empty.
        """
        keys = set(observation_spec.keys(include_nested=True, leaves_only=True))
        for name, key in self._inputs.items():
            if key is not None and key not in keys and (key,) not in keys:
                have = ", ".join(sorted(str(k) for k in keys))
                hint = (
                    " (class_index comes from a SegmentationTransform before this one, or set "
                    "class_index_key=/class_probs_key= to your segmentation)"
                    if name in ("class_index", "confidence", "class_probs")
                    else f"; set {name}_key= to the key that holds it"
                    + (" or None" if name in ("phase", "rgb") else "")
                )
                raise KeyError(
                    f"SemanticMapTransform reads {key!r} ({name}_key) but the env observes no such "
                    f"entry{hint}; the env observes: {have}"
                )

    def _new_map(self) -> SemanticVoxelMap:
        return SemanticVoxelMap(**self.map_options)

    def _ensure_envs(self, n: int) -> None:
        """One pair of maps per env; the batch size is fixed once known."""
        if not self._maps:
            self._maps = [[self._new_map() for _ in PHASE_NAMES] for _ in range(n)]
            # One tensor per env and phase: each is updated in place.
            self._plans = [
                [torch.zeros(self._top_down_shape) for _ in PHASE_NAMES] for _ in range(n)
            ]
            columns = math.prod(self._maps[0][0].grid.shape[:2])
            self._stale = [
                [torch.zeros(columns, dtype=torch.bool) for _ in PHASE_NAMES] for _ in range(n)
            ]
            self._phases = [0] * n
        elif len(self._maps) != n:
            raise ValueError(
                f"this SemanticMapTransform holds maps for {len(self._maps)} envs, got a batch "
                f"of {n}; use one transform per env (or per batched env)"
            )

    def _fuse(self, index: int, frame: TensorDictBase) -> None:
        phase = self._phase_of(frame)
        vmap = self._maps[index][phase]
        get = {name: None if key is None else frame.get(key) for name, key in self._inputs.items()}
        observed = vmap.update(
            get["depth"],
            self._intrinsics(get["intrinsics"]),
            get["pose"],
            class_index=get["class_index"],
            confidence=get["confidence"],
            class_probs=get["class_probs"],
            rgb=get["rgb"],
        )
        if not observed:
            self._warn_if_outside_grid(vmap, get["depth"], get["pose"])
        # Only the cells of the columns this frame touched can have changed (touched_columns
        # covers carving's decays and deletions too): mark those columns, a single indexed
        # write; their cells are found and recomputed when the output is written.
        self._stale[index][phase][vmap.touched_columns()] = True
        self._phases[index] = phase

    def _plan(self, index: int, phase: int) -> torch.Tensor:
        """One env's and phase's top-down map, its stale cells recomputed first."""
        vmap, plan, stale = (
            self._maps[index][phase],
            self._plans[index][phase],
            self._stale[index][phase],
        )
        if stale.any():
            cells = vmap.column_cells(stale.nonzero().squeeze(1), cell_size=self.cell_size)
            plan.view(vmap.num_classes, -1)[:, cells] = vmap.top_down(
                cell_size=self.cell_size, z_range=self.z_range, cells=cells
            )
            stale.zero_()
        return plan

    def _intrinsics(self, k: torch.Tensor) -> torch.Tensor:
        """``K`` in the project's pixel-centre convention (see :data:`PIXEL_CENTERS`)."""
        shift = PIXEL_CENTERS[self.pixel_centers]
        if not shift:
            return k
        k = k.clone()
        k[..., :2, 2] -= shift
        return k

    def _warn_if_outside_grid(
        self, vmap: SemanticVoxelMap, depth: torch.Tensor, pose: torch.Tensor
    ) -> None:
        """Warn (once) when a frame with usable depth put no point in the grid."""
        if self._warned_outside_grid:
            return
        usable = torch.as_tensor(depth)
        if not ((usable > 0) & (usable <= vmap.max_range)).any():
            return  # nothing to map: not the grid's fault
        self._warned_outside_grid = True
        warnings.warn(
            f"SemanticMapTransform: a frame's points all fall outside the map's grid "
            f"(pose {[round(float(v), 3) for v in torch.as_tensor(pose).reshape(-1)]}, grid "
            f"{vmap.grid}); the pose must be relative to the episode start (pose_key), or "
            "give map_options={'grid': VoxelGrid(...)} covering the scene. Warned once.",
            RuntimeWarning,
            stacklevel=2,
        )

    def _phase_of(self, frame: TensorDictBase) -> int:
        key = self._inputs["phase"]
        phase = 0 if key is None else int(frame.get(key).reshape(-1)[0])
        if not 0 <= phase < len(PHASE_NAMES):
            raise ValueError(f"{key!r} must be 0 (walkthrough) or 1 (unshuffle), got {phase}")
        return phase

    def _top_down(self, vmap: SemanticVoxelMap) -> torch.Tensor:
        """The full top-down map of ``vmap`` (what the kept maps equal)."""
        return vmap.top_down(cell_size=self.cell_size, z_range=self.z_range)

    def _write(self, tensordict: TensorDictBase) -> TensorDictBase:
        batch = tensordict.batch_size
        for key in self.out_keys:
            name = key[-1]
            if name == "top_down":  # each env's current phase
                plans = [self._plan(index, phase) for index, phase in enumerate(self._phases)]
            else:
                phase = PHASE_NAMES.index(name)
                plans = [self._plan(index, phase) for index in range(len(self._plans))]
            tensordict.set(key, self._output(plans).reshape(*batch, *self._out_shape))
        return tensordict

    def _output(self, plans: list[torch.Tensor]) -> torch.Tensor:
        """The kept float32 maps as one output ``(n, C_out, X, Y)``: a copy, channel-selected, cast.

        A copy, so the outputs keep their values when the kept maps change. The conversion
        works in place on that copy, a few passes over C_out x 64 x 64 values: about 0.2 ms
        a frame for uint8 over all 66 classes (float32: 0.06 ms), against milliseconds for
        the fusion (benchmarks/map_compact.py measures it).
        """
        if self._channels is None:
            out = torch.stack(plans)
        else:
            out = torch.empty((len(plans), *self._out_shape))
            for index, plan in enumerate(plans):
                torch.index_select(plan, 0, self._channels, out=out[index])
        if self.top_down_dtype == torch.uint8:
            # The clamp guards the cast: a float16-rounded probability a hair above 1 must
            # give 255, not wrap around to 0. The cast goes through int16 (exact for 0..255)
            # because torch's CPU float32 -> uint8 cast is about 3x slower than float32 ->
            # int16 -> uint8 (about 180 against 60 us for 66 x 64 x 64, one thread).
            out = out.mul_(UINT8_SCALE).round_().clamp_(max=UINT8_SCALE)
            return out.to(torch.int16).to(torch.uint8)
        return out.to(self.top_down_dtype)  # float32: no copy


def ground_truth_map_transform(**options) -> SemanticMapTransform:
    """A :class:`SemanticMapTransform` fed by the simulator's ground-truth segmentation.

    The "GT Segmentation" setting: class index from ``("privileged", "semantic")``
    with confidence 1, so the env must be built with ``privileged=True``.

    Args:
        **options: keyword-only; any other :class:`SemanticMapTransform` option.

    Returns:
        The transform.

    Examples:
        >>> transform = ground_truth_map_transform(both_phases=True)
        >>> transform.out_keys[0]
        ('map', 'top_down')
    """
    return SemanticMapTransform(class_index_key=("privileged", "semantic"), **options)


def _frames(tensordict: TensorDictBase) -> Sequence[TensorDictBase]:
    """Each env's frame, in the flat batch order; an unbatched tensordict is its own frame.

    (Not reshaped then: reshaping and indexing a simulator step's tensordict costs about
    0.3 ms, 1-2% of the step.)
    """
    if tensordict.batch_dims == 0:
        return [tensordict]
    flat = tensordict.reshape(-1)
    return [flat[index] for index in range(flat.batch_size[0])]


def _as_tuple(key: NestedKey | Sequence[str]) -> tuple[str, ...]:
    return (key,) if isinstance(key, str) else tuple(key)


def _checked_dtype(dtype: str | torch.dtype) -> torch.dtype:
    """The ``torch.dtype`` of a ``top_down_dtype`` option (a name or the dtype itself)."""
    if isinstance(dtype, torch.dtype) and dtype in TOP_DOWN_DTYPES.values():
        return dtype
    if isinstance(dtype, str) and dtype in TOP_DOWN_DTYPES:
        return TOP_DOWN_DTYPES[dtype]
    valid = ", ".join(repr(name) for name in TOP_DOWN_DTYPES)
    raise ValueError(f"top_down_dtype must be one of {valid} (or that torch dtype), got {dtype!r}")


def _checked_classes(classes: Sequence[str] | None) -> tuple[str, ...] | None:
    """``top_down_classes`` as a tuple of known, distinct class names (``None`` stays)."""
    if classes is None:
        return None
    if isinstance(classes, str):  # a str is a Sequence[str]: "mug" would be m, u, g
        raise TypeError(f"top_down_classes must be a sequence of class names, got {classes!r}")
    names = tuple(classes)
    if not names:
        raise ValueError("top_down_classes must name at least one class (None: all of them)")
    unknown = [name for name in names if name not in CLASS_INDEX]
    if unknown:
        raise ValueError(
            f"unknown top_down_classes {unknown!r}; valid classes (envs.CLASSES): "
            f"{', '.join(CLASSES)}"
        )
    repeated = sorted({name for name in names if names.count(name) > 1})
    if repeated:
        raise ValueError(f"top_down_classes names {repeated!r} more than once")
    return names
