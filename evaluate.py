"""Evaluate an agent on a benchmark split and write its RoomR metrics.

Usage::

    python evaluate.py agent=expert split=val episodes=100 output_dir=outputs/eval/expert_val
    python evaluate.py agent=mass perception=gt search=oracle split=val episodes=100

With ``figures=true``, agents with maps (``agent=mass``) also get a picture per
episode in ``output_dir/figures/``: both maps, the matched instances, the
disagreements as arrows beside the true changes, and the episode's metrics.
With ``video=true``, every episode is filmed into ``output_dir/videos/`` (MP4,
a frame per step: RGB and depth, beside the map as it grows for ``agent=mass``).

``agent=mass`` (:class:`mass_rl.agent.MassAgent`) takes its segmenter from
the ``perception`` group (``gt``: ground truth, privileged; ``learned``: the
shipped checkpoint) and its exploration from the ``search`` group
(``random``, ``frontier``, ``oracle``: ground-truth targets, privileged).

Only configurations that need ground truth (``agent=expert``, ``perception=gt``,
``search=oracle``) get a simulator built with ``privileged=True``, and the task.
Every other one runs on a simulator built with ``privileged=False``, and its
agent's builder gets neither that simulator (only its :class:`PublicSim`) nor
the task. Scores that need ground truth (``disagreement_precision``, ...) are
computed here, from the task, after each episode: no agent holds ground truth.

Episodes run in ``launcher.workers`` processes of this machine (``launcher=local``;
default ``auto``: one per core, never more than the episodes left; ``1``: in
this process, no worker), or in Ray actors (``launcher=ray``: a local Ray, or
the cluster at ``launcher.address``; ``auto``: one per CPU of the cluster),
each with its own simulator, built once; the records are the same whatever
the launcher and the number of workers, but for ``wall_s`` (docs/scaling.md).

Writes ``output_dir/episodes.jsonl`` (one record per episode) and
``output_dir/summary.json`` (``{"episodes": N, "metrics": {name: {"mean": m,
"ci68": h}}}``, rewritten after every episode), then prints the table. This
process alone writes them, a record as it arrives from a worker. Rerunning
with the same ``output_dir`` resumes: finished episodes are skipped.
"""

from __future__ import annotations

import functools
import hashlib
import logging
import os
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import hydra
from omegaconf import DictConfig, OmegaConf

from envs.cli import ConfigError, exit_on_config_error
from mass_rl.evaluation import (
    EpisodeStore,
    episode_record,
    format_table,
    metric_names,
    record_episodes,
    run_episode,
    summarize,
    to_jsonable,
    write_json_atomic,
)
from mass_rl.evaluation.launcher import RAY_INSTALL, import_ray, process_map, ray_map

__all__ = [
    "AGENTS",
    "LAUNCHERS",
    "SPLITS",
    "SPLIT_CHOICES",
    "AgentSpec",
    "ConfigError",
    "PublicSim",
    "episode_seed",
    "experiment_overrides",
    "run",
    "task_keys",
    "validate_config",
]

SPLITS: tuple[str, ...] = ("train", "val", "test")
# Status lines (what runs, what resumes) go to this logger; Hydra shows INFO on the console
# and in its run log (``hydra/job_logging=disabled`` silences it). The table is the output.
_log = logging.getLogger("evaluate")
CUSTOM_SPLIT = "custom"  # split=custom: the tasks of the config's ``tasks`` group
TUNE_SPLIT = "tune"  # split=tune: the train tasks set aside for tuning (envs.tuning_tasks)
SPLIT_CHOICES = (*SPLITS, TUNE_SPLIT, CUSTOM_SPLIT)  # what split= may be
#: ``launcher.name`` choices (``configs/launcher/<name>.yaml``): where episodes run.
LAUNCHERS: tuple[str, ...] = ("local", "ray")
#: ``+agent.matching=``: how agent=mass pairs instances across its maps (see ``_matching``).
MATCHINGS: tuple[str, ...] = ("color", "features")
DEFAULT_FEATURE_CHECKPOINT = "checkpoints/segmenter.pt"
DEFAULT_FEATURE_MAX_COST = 0.5  # the colour gate's value, set before any run
AUTO_WORKERS = "auto"  # launcher.workers=auto: one worker process per core


@dataclass(frozen=True)
class AgentSpec:
    """How to build one agent kind.

    Args:
        build: ``build(sim, task, key, agent_cfg) -> agent``, called once per
            episode. Unless the config is privileged, ``sim`` is the
            simulator's :class:`PublicSim` and ``task`` is ``None``.
        privileged: whether the agent reads ground-truth simulator state (the
            simulator is then built with ``privileged=True``, and ``build``
            gets it and the task), or a function of the agent config that
            says so.
        score: ``score(agent, task) -> fields``, called after each episode:
            record fields the evaluation computes from the task's ground
            truth about what the agent reported (``None``: none).
    """

    build: Callable[[Any, Any, Any, DictConfig], Any]
    privileged: bool | Callable[[DictConfig], bool] = False
    score: Callable[[Any, Any], Mapping[str, Any]] | None = None

    def needs_privileged(self, agent_cfg: DictConfig) -> bool:
        """Whether the simulator must give privileged observations to this agent config."""
        return bool(self.privileged(agent_cfg) if callable(self.privileged) else self.privileged)


@dataclass(frozen=True)
class PublicSim:
    """What an agent without privileges may know of the simulator, and nothing more.

    A non-privileged agent's builder gets this in place of the simulator: the
    action names and the observation layout, copied, with no reference back
    to the simulator. So there is no ``world``, ``task``, ``changed_seen()``
    or other road to ground truth to take, not just none that is allowed.

    Args:
        action_names: the simulator's action names, by index.
        fields: its ``observation_fields()`` (``None``: it has none).

    Examples:
        >>> from envs import RearrangeSim
        >>> sim = RearrangeSim(width=32, height=32)
        >>> public = PublicSim.of(sim)
        >>> public.action_names == sim.action_names, hasattr(public, "world")
        (True, False)
        >>> sim.close()
    """

    action_names: tuple[str, ...]
    fields: Mapping[str, Any] | None = None

    @classmethod
    def of(cls, sim: Any) -> PublicSim:
        """The public face of ``sim``.

        Raises:
            ValueError: for a simulator built with ``privileged=True`` (its
                observation layout itself holds the ground truth's).
        """
        fields = sim.observation_fields() if hasattr(sim, "observation_fields") else None
        if getattr(sim, "privileged", False) or (fields is not None and "privileged" in fields):
            raise ValueError("a privileged simulator has no public face; build it unprivileged")
        return cls(tuple(sim.action_names), None if fields is None else dict(fields))

    def observation_fields(self) -> dict[str, Any]:
        """The simulator's observation layout (``RearrangeSim.observation_fields``).

        Raises:
            AttributeError: if the simulator had none.
        """
        if self.fields is None:
            raise AttributeError("this simulator describes no observation fields")
        return dict(self.fields)


def episode_seed(seed: int, episode_id: str) -> int:
    """A per-episode seed: ``seed`` plus a stable (process-independent) hash of the id.

    Args:
        seed: the base seed from the config.
        episode_id: the task key id, e.g. ``"val/kitchen/0/3"``.

    Returns:
        An integer in ``[0, 2**32)``.

    Examples:
        >>> episode_seed(0, "val/kitchen/0/3") == episode_seed(0, "val/kitchen/0/3")
        True
        >>> episode_seed(0, "val/kitchen/0/3") != episode_seed(1, "val/kitchen/0/3")
        True
    """
    digest = hashlib.sha256(episode_id.encode("utf-8")).digest()
    return (int(seed) + int.from_bytes(digest[:4], "little")) % 2**32


def _build_expert(sim: Any, task: Any, key: Any, agent_cfg: DictConfig) -> Any:
    from envs.expert import GreedyExpert

    return GreedyExpert(sim)


def _build_random(sim: Any, task: Any, key: Any, agent_cfg: DictConfig) -> Any:
    from envs.agents import RandomAgent

    return RandomAgent(num_actions=len(sim.action_names), seed=episode_seed(agent_cfg.seed, key.id))


@functools.cache
def _learned_segmenter(checkpoint: str) -> Any:
    """One loaded checkpoint for all episodes."""
    from mass_rl.perception import LearnedSegmenter

    return LearnedSegmenter(checkpoint=checkpoint)


def _build_mass(sim: Any, task: Any, key: Any, agent_cfg: DictConfig) -> Any:
    from mass_rl.agent import MassAgent
    from mass_rl.evaluation.ground_truth import ground_truth_changes, ground_truth_openables
    from mass_rl.perception import GroundTruthSegmenter
    from mass_rl.rearrange import InstanceExtractor, MapDisagreementDetector
    from mass_rl.search import make_search_policy

    search = dict(agent_cfg.search)
    name = search.pop("name")
    if name == "oracle":  # the "GT Semantic Search" ablation: where the changed things are
        moved, opened = ground_truth_changes(task), ground_truth_openables(task)
        # Both places of each moved object in both phases: each map then also sees the
        # other phase's place empty, the evidence a move needs.
        places = [m.goal_position for m in moved] + [m.current_position for m in moved]
        search["targets"] = {phase: places + [o.position for o in opened] for phase in (0, 1)}
    perception = agent_cfg.perception
    segmenter = (
        GroundTruthSegmenter()
        if perception.name == "gt"
        else _learned_segmenter(str(perception.checkpoint))
    )
    extractor = InstanceExtractor(
        threshold=float(agent_cfg.instance_threshold),
        min_voxels=int(agent_cfg.perception.min_instance_voxels),
    )
    memory, matcher = _matching(agent_cfg)
    return MassAgent(
        segmenter=segmenter,
        search=make_search_policy(name, **search),
        detector=MapDisagreementDetector(extractor=extractor, matcher=matcher),
        feature_memory=memory,
        explore_steps=tuple(agent_cfg.explore_steps),
        max_attempts=int(agent_cfg.max_attempts),
        seed=episode_seed(agent_cfg.seed, key.id),
        map_options={
            "detection_threshold": float(perception.detection_threshold),
            "pixel_stride": int(agent_cfg.pixel_stride),
        },
    )


@functools.cache
def _feature_encoder(checkpoint: str) -> Any:
    """One loaded feature encoder for all episodes."""
    from mass_rl.rearrange import SegmenterFeatures

    return SegmenterFeatures(checkpoint=checkpoint)


def _matching(agent_cfg: DictConfig) -> tuple[Any, Any]:
    """The feature memory and instance matcher of ``+agent.matching`` (default mean colour).

    ``+agent.matching=features`` matches instances on the shipped segmenter's image
    features (paper Appendix H; ``+agent.feature_checkpoint=`` another segmenter's;
    ``+agent.feature_max_cost=`` the matcher's gate in cosine distance, ``null``: none).
    The option is absent from configs/agent/mass.yaml so that the cache keys of every
    colour-matching configuration stay as they were.
    """
    from mass_rl.rearrange import FeatureDistance, FeatureMemory, InstanceMatcher

    if agent_cfg.get("matching", "color") == "color":
        return None, None
    checkpoint = str(agent_cfg.get("feature_checkpoint", DEFAULT_FEATURE_CHECKPOINT))
    memory = FeatureMemory(encoder=_feature_encoder(checkpoint))
    gate = agent_cfg.get("feature_max_cost", DEFAULT_FEATURE_MAX_COST)
    matcher = InstanceMatcher(cost=FeatureDistance(memory), max_cost=gate)
    return memory, matcher


def _score_mass(agent: Any, task: Any, sim: Any = None) -> dict[str, Any]:
    """Precision, recall and failure reasons of the disagreements the agent reported.

    With the simulator (the runner passes it, as the episode left it), also the
    record's ``objects``: each initially misplaced object, and whether it was fixed.
    """
    from mass_rl.evaluation.ground_truth import ground_truth_scores

    if sim is None:
        return ground_truth_scores(task, agent.disagreements)
    return ground_truth_scores(
        task, agent.disagreements, start_poses=sim.start_poses(), end_poses=sim.current_poses()
    )


def _build_ppo(sim: Any, task: Any, key: Any, agent_cfg: DictConfig) -> Any:
    from baselines.ppo import PPOAgent

    try:
        return PPOAgent(
            checkpoint=agent_cfg.checkpoint,
            sim=sim,
            deterministic=bool(agent_cfg.deterministic),
            seed=episode_seed(agent_cfg.seed, key.id),
        )
    except (FileNotFoundError, ValueError) as error:
        raise ConfigError(f"agent.checkpoint: {error}") from None


@functools.cache
def _sb3_model(checkpoint: str, deterministic: bool) -> Any:
    from baselines.sb3_ppo import SB3PPOAgent

    try:
        return SB3PPOAgent.load(checkpoint, deterministic=deterministic)
    except (FileNotFoundError, ValueError) as error:
        raise ConfigError(f"agent.checkpoint: {error}") from None


def _build_sb3_ppo(sim: Any, task: Any, key: Any, agent_cfg: DictConfig) -> Any:
    model = _sb3_model(str(agent_cfg.checkpoint), bool(agent_cfg.deterministic))
    return model.with_seed(episode_seed(agent_cfg.seed, key.id))


def _mass_is_privileged(agent_cfg: DictConfig) -> bool:
    return agent_cfg.perception.name == "gt" or agent_cfg.search.name == "oracle"


#: Agent name (``configs/agent/<name>.yaml``'s ``name``) -> how to build it.
AGENTS: dict[str, AgentSpec] = {
    "expert": AgentSpec(_build_expert, privileged=True),
    "random": AgentSpec(_build_random),
    "mass": AgentSpec(_build_mass, privileged=_mass_is_privileged, score=_score_mass),
    "ppo": AgentSpec(_build_ppo),
    "sb3_ppo": AgentSpec(_build_sb3_ppo),
}


def _positive_int(value: Any, name: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise ConfigError(f"{name} must be an integer, got {value!r}")
    if value < 1:
        raise ConfigError(f"{name} must be >= 1, got {value}")
    return value


def _validate_split(cfg: DictConfig) -> None:
    if cfg.split not in SPLIT_CHOICES:
        raise ConfigError(
            f"split={cfg.split!r} is not a split; choose one of {', '.join(SPLITS)}, "
            f"{TUNE_SPLIT} (train tasks set aside for tuning), or {CUSTOM_SPLIT} with "
            "tasks.scene_seeds=[...] for a task set of your own"
        )


def task_keys(cfg: DictConfig, split_tasks: Callable[[str], Sequence[Any]]) -> list[Any]:
    """The config's tasks: a split, ``split=tune`` or ``split=custom``'s set, then ``env``'s subset.

    Args:
        cfg: the composed config.
        split_tasks: ``split -> task keys`` (``envs.split_tasks``).

    Returns:
        The task keys, in evaluation order (the first N are an N-episode run).

    Raises:
        ConfigError: for a bad ``split=custom`` task set or ``env`` subset.
    """
    from envs.tasks.splits import filter_tasks, tuning_tasks

    if cfg.split == CUSTOM_SPLIT:
        keys = _custom_task_keys(cfg)
    else:
        keys = list(tuning_tasks() if cfg.split == TUNE_SPLIT else split_tasks(cfg.split))
    if cfg.env.get("room_types") is None and cfg.env.get("episode_indices") is None:
        return keys
    try:
        return list(
            filter_tasks(
                keys,
                room_types=_list_or_none(cfg.env.get("room_types")),
                episode_indices=_list_or_none(cfg.env.get("episode_indices")),
            )
        )
    except ValueError as error:
        raise ConfigError(f"env.room_types / env.episode_indices: {error}") from None


def _custom_task_keys(cfg: DictConfig) -> list[Any]:
    """``split=custom``: the tasks of the ``tasks`` group (:func:`envs.custom_tasks`)."""
    from envs.tasks.splits import custom_tasks

    tasks = cfg.get("tasks") or {}
    if not tasks.get("scene_seeds"):
        raise ConfigError(
            "split=custom runs the tasks of tasks.scene_seeds=[...] (with tasks.room_types, "
            "tasks.episode_indices and the label tasks.name); none given"
        )
    try:
        return list(
            custom_tasks(
                str(tasks.get("name", CUSTOM_SPLIT)),
                scene_seeds=list(tasks.scene_seeds),
                room_types=_list_or_none(tasks.get("room_types")),
                episode_indices=_list_or_none(tasks.get("episode_indices")),
            )
        )
    except ValueError as error:
        raise ConfigError(f"tasks: {error}") from None


def _list_or_none(value: Any) -> list | None:
    return None if value is None else list(value)


def validate_config(
    cfg: DictConfig, available: int, *, agents: Mapping[str, AgentSpec] | None = None
) -> None:
    """Check an evaluation config before anything runs.

    Args:
        cfg: the composed config (``configs/config.yaml``).
        available: how many episodes the chosen split has.
        agents: keyword-only; the agent registry (default :data:`AGENTS`).

    Raises:
        ConfigError: (a ``ValueError``) naming the bad key and the valid
            choices: an unknown split, agent or launcher, ``episodes`` outside
            ``1..available``, an empty ``output_dir``, a non-positive image
            size or step budget, ``launcher.workers`` neither a positive
            integer nor ``auto``, or ``launcher=ray`` without Ray installed.

    Examples:
        >>> cfg = OmegaConf.create({"split": "val", "episodes": 0, "agent": {"name": "expert"}})
        >>> validate_config(cfg, available=20)  # doctest: +ELLIPSIS
        Traceback (most recent call last):
        ...
        envs.cli.ConfigError: episodes=0 is out of range: split 'val' has 20 episodes; ...
    """
    agents = AGENTS if agents is None else agents
    _validate_split(cfg)
    name = cfg.agent.name
    if name not in agents:
        raise ConfigError(f"unknown agent {name!r}; valid agents: {', '.join(sorted(agents))}")
    if name == "mass":
        _validate_matching(cfg.agent)
    episodes = cfg.episodes
    if isinstance(episodes, bool) or not isinstance(episodes, int):
        raise ConfigError(f"episodes must be an integer, got {episodes!r}")
    if not 1 <= episodes <= available:
        raise ConfigError(
            f"episodes={episodes} is out of range: split {cfg.split!r} has {available} "
            f"episodes; use 1 <= episodes <= {available}"
        )
    if "output_dir" in cfg and not str(cfg.output_dir).strip():
        raise ConfigError("output_dir must not be empty")
    if "env" in cfg:
        env = cfg.env
        for key in ("width", "height", "max_steps_walkthrough", "max_steps_unshuffle"):
            _positive_int(env[key], f"env.{key}")
        if not 0 < float(env.fov_deg) < 180:
            raise ConfigError(f"env.fov_deg must be in (0, 180), got {env.fov_deg}")
    if "launcher" in cfg:
        _validate_launcher(cfg.launcher)


def _validate_matching(agent: DictConfig) -> None:
    matching = agent.get("matching", "color")
    if matching not in MATCHINGS:
        raise ConfigError(f"agent.matching must be one of {', '.join(MATCHINGS)}, got {matching!r}")
    gate = agent.get("feature_max_cost", DEFAULT_FEATURE_MAX_COST)
    if gate is not None and (isinstance(gate, bool) or not isinstance(gate, int | float)
                             or not 0 <= gate < float("inf")):  # fmt: skip
        raise ConfigError(
            f"agent.feature_max_cost must be a cosine distance >= 0 or null (no gate), got {gate!r}"
        )
    checkpoint = Path(str(agent.get("feature_checkpoint", DEFAULT_FEATURE_CHECKPOINT)))
    if matching == "features" and not checkpoint.is_file():
        raise ConfigError(
            f"agent.feature_checkpoint {str(checkpoint)!r} is not a file; give a segmentation "
            "checkpoint (train.py algo=segmentation writes one)"
        )


def _validate_launcher(launcher: DictConfig) -> None:
    if launcher.get("name") not in LAUNCHERS:
        raise ConfigError(
            f"unknown launcher {launcher.get('name')!r}; valid launchers: {', '.join(LAUNCHERS)}"
        )
    workers = launcher.get("workers")
    if workers != AUTO_WORKERS and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise ConfigError(
            f"launcher.workers must be a positive integer or {AUTO_WORKERS}, got {workers!r}"
        )
    if launcher.get("name") == "ray":
        address = launcher.get("address")
        if address is not None and not isinstance(address, str):
            raise ConfigError(
                "launcher.address must be empty (a local Ray), auto or a cluster's address, "
                f"got {address!r}"
            )
        try:
            import_ray()
        except ImportError:
            raise ConfigError(
                f"launcher=ray needs Ray, which is not installed; install it with `{RAY_INSTALL}`"
            ) from None


def _launch(cfg: DictConfig, runner: Callable[[Any], Any], left: int) -> Callable[..., Any]:
    """``run_keys(todo) -> records``: where the ``left`` episodes run (``cfg.launcher``).

    ``launcher=ray``: Ray actors (:func:`~mass_rl.evaluation.launcher.ray_map`), even
    one; ``launcher=local`` (or none): :func:`_workers` processes here, or this one.
    """
    launcher = cfg.get("launcher") or {}
    if launcher.get("name") == "ray":
        workers = launcher.get("workers", AUTO_WORKERS)
        address = launcher.get("address") or ""
        _log.info(
            "running on Ray workers (launcher=ray): %s, on %s",
            "one per CPU" if workers == AUTO_WORKERS else workers,
            f"the Ray at {address}" if address else "a local Ray",
        )  # fmt: skip
        workers = None if workers == AUTO_WORKERS else int(workers)
        return functools.partial(ray_map, runner, workers=workers, address=address)
    workers = _workers(cfg, left)
    if workers > 1:
        _log.info("running on %d worker processes (launcher=local)", workers)
        return functools.partial(process_map, runner, workers=workers)
    return functools.partial(map, runner)


def _workers(cfg: DictConfig, left: int) -> int:
    """How many processes run the ``left`` episodes (1: this one, no worker process).

    ``launcher.workers``, ``auto`` for one per core this process may use (its CPU
    affinity, which containers and ``taskset`` narrow), never more than there are
    episodes left; a config without a ``launcher`` runs here.
    """
    workers = (cfg.get("launcher") or {}).get("workers", 1)
    wanted = len(os.sched_getaffinity(0)) if workers == AUTO_WORKERS else int(workers)
    return max(1, min(wanted, left))


def _check_resumable(
    store: EpisodeStore, *, split: str, agent_config: Any, env_config: Any
) -> None:
    """Refuse to mix episodes of another configuration into one output_dir."""
    want = {"split": split, "agent": to_jsonable(agent_config), "env": to_jsonable(env_config)}
    for record in store.records():
        for name, value in want.items():
            if record.get(name) != value:
                raise ConfigError(
                    f"{store.path} already holds episodes with {name}={record.get(name)!r}, "
                    f"but this run has {name}={value!r}; use another output_dir "
                    "(or delete that one) to start afresh"
                )


@dataclass
class _EpisodeRunner:
    """One process's share of the evaluation: a task key in, its episode's record out.

    Picklable, so that each worker process of ``launcher=local`` (each actor of
    ``launcher=ray``) gets its own and builds its own simulator once, at its first episode;
    ``launcher.workers=1`` runs the same one in the driver. A record depends
    on nothing but its key and the config, not on which process ran it nor
    after which episode: the agent is built for each episode and seeded by
    :func:`episode_seed`, and ``sim.reset(task)`` puts the room in the task's
    state. The episode's figure and video are written here, where the agent
    lives.

    Args:
        cfg: the composed config.
        spec: how to build its agent.
        make_sim: builds the simulator from keyword arguments.
    """

    cfg: DictConfig
    spec: AgentSpec
    make_sim: Callable[..., Any]
    _sims: tuple[Any, Any] | None = field(default=None, init=False, repr=False)

    @property
    def privileged(self) -> bool:
        return self.spec.needs_privileged(self.cfg.agent)

    @property
    def agent_config(self) -> dict[str, Any]:
        """The agent's config as every record stores it."""
        return OmegaConf.to_container(self.cfg.agent, resolve=True)

    @property
    def env_config(self) -> dict[str, Any]:
        """The env's config as every record stores it."""
        return OmegaConf.to_container(self.cfg.env, resolve=True)

    def _simulator(self) -> tuple[Any, Any]:
        """This process's simulator and what the agent's builder gets of it (built once)."""
        if self._sims is None:
            import torch  # here: a driver of worker processes runs no episode and needs none

            # Agents run many small tensor ops: several threads per op only thrash on a few cores.
            torch.set_num_threads(int(self.cfg.get("threads", 1)))
            env = self.cfg.env
            sim = self.make_sim(
                width=int(env.width),
                height=int(env.height),
                fov_deg=float(env.fov_deg),
                max_steps=(int(env.max_steps_walkthrough), int(env.max_steps_unshuffle)),
                privileged=self.privileged,
            )
            # Nothing to leak: an unprivileged agent plays a simulator without ground truth, and
            # its builder sees neither that simulator (only its public face) nor the task.
            self._sims = (sim, sim if self.privileged else PublicSim.of(sim))
        return self._sims

    def __call__(self, key: Any) -> dict[str, Any]:
        """Run ``key``'s episode (filmed with ``video=true``, drawn with ``figures=true``).

        Returns:
            The episode's record, not yet stored.
        """
        sim, agent_sim = self._simulator()
        task = key.make()
        agent = self.spec.build(agent_sim, task if self.privileged else None, key, self.cfg.agent)
        out, name = Path(self.cfg.output_dir), key.id.replace("/", "_")
        played = agent
        if self.cfg.get("video"):
            from mass_rl.evaluation.video import VideoAgent, ground_truth_window

            window = ground_truth_window(task)
            played = VideoAgent(agent, out / "videos" / f"{name}.mp4", window=window)
        env = self.cfg.env
        # A safety net against a simulator that never ends an episode.
        step_limit = 2 * (int(env.max_steps_walkthrough) + int(env.max_steps_unshuffle)) + 16
        # Ground-truth scores: the evaluation's, never the agent's.
        result = run_episode(sim, played, task, step_limit=step_limit, score=self.spec.score)
        if played is not agent:
            played.close()
        record = episode_record(
            key, result, agent_config=self.agent_config, extra_fields={"env": self.env_config}
        )
        if self.cfg.get("figures") and hasattr(agent, "maps"):
            from mass_rl.evaluation.show_agent import save_ground_truth_figure

            # The task's ground truth is the evaluation's to draw, never the agent's to hold.
            figure = out / "figures" / f"{name}.png"
            save_ground_truth_figure(agent, figure, task=task, record=to_jsonable(record))
        return record

    def close(self) -> None:
        """Close this process's simulator, if it built one."""
        close = getattr(self._sims[0], "close", None) if self._sims else None
        if callable(close):
            close()


def run(
    cfg: DictConfig,
    *,
    split_tasks: Callable[[str], Sequence[Any]] | None = None,
    make_sim: Callable[..., Any] | None = None,
    agents: Mapping[str, AgentSpec] | None = None,
    progress: bool = True,
) -> dict[str, Any]:
    """Run (or resume) an evaluation described by ``cfg``.

    The episodes run in this process with ``launcher.workers=1``, else in
    worker processes (:func:`mass_rl.evaluation.launcher.process_map`), or
    with ``launcher=ray`` in Ray actors (:func:`~mass_rl.evaluation.launcher.ray_map`),
    that each build one simulator and send back records; this process alone
    stores them, one by one as they come, and rewrites the summary after
    each. The records are the same whatever the launcher and the number of
    workers (but for ``wall_s``).

    Args:
        cfg: the composed config.
        split_tasks: keyword-only; ``split -> task keys`` (default
            ``envs.split_tasks``).
        make_sim: keyword-only; builds the simulator from keyword arguments
            (default ``envs.RearrangeSim``). With more than one worker it and
            the agent specs travel to the workers by pickle: module-level
            functions and classes only.
        agents: keyword-only; the agent registry (default :data:`AGENTS`).
        progress: keyword-only; show a progress bar.

    Returns:
        The summary written to ``output_dir/summary.json``.

    Raises:
        ConfigError: for an invalid config, or an ``output_dir`` holding
            episodes of another configuration.
        RuntimeError: if an episode killed three worker processes.
    """
    agents = AGENTS if agents is None else agents
    _validate_split(cfg)
    if split_tasks is None or make_sim is None:
        import envs

        split_tasks = split_tasks or envs.split_tasks
        make_sim = make_sim or envs.RearrangeSim
    all_keys = task_keys(cfg, split_tasks)
    if cfg.split == CUSTOM_SPLIT:  # a set of your own runs whole unless episodes= asks fewer
        cfg = OmegaConf.merge(cfg, {"episodes": min(int(cfg.episodes), len(all_keys))})
    validate_config(cfg, len(all_keys), agents=agents)
    keys = all_keys[: cfg.episodes]
    label = keys[0].split  # the split, or the custom set's name: what records say
    key_ids = [key.id for key in keys]
    runner = _EpisodeRunner(cfg, agents[cfg.agent.name], make_sim)

    out = Path(cfg.output_dir)
    try:
        store = EpisodeStore(out / "episodes.jsonl")
    except ValueError as error:  # a damaged line other than the last: nothing is guessed
        raise ConfigError(
            f"{error}; repair or delete that line (its episode is then run again), or use "
            "another output_dir"
        ) from None
    _check_resumable(
        store, split=label, agent_config=runner.agent_config, env_config=runner.env_config
    )
    resumed = len(set(key_ids) & store.done_ids())
    beyond = len(store) - resumed
    _log.info(
        "agent %r on %d of %d %r episodes -> %s", cfg.agent.name, len(keys), len(all_keys),
        label, out,
    )  # fmt: skip
    if resumed:
        _log.info(
            "resuming: %d of %d episodes already in %s, skipping them; %d to run",
            resumed, len(keys), store.path, len(keys) - resumed,
        )  # fmt: skip
    if beyond:
        _log.info(
            "note: %s holds %d more episodes beyond these %d; they are kept but left out of "
            "the summary", store.path, beyond, len(keys),
        )  # fmt: skip

    summary_path = out / "summary.json"

    def current_summary() -> dict[str, Any]:
        by_id = {r["id"]: r for r in store.records()}
        records = [by_id[i] for i in key_ids if i in by_id]
        return summarize(records, metric_names(records))

    def write_summary(_record: dict | None = None) -> None:
        write_json_atomic(summary_path, current_summary())

    write_summary()  # consistent with episodes.jsonl even before the first episode ends

    run_keys = _launch(cfg, runner, len(keys) - resumed)
    try:
        record_episodes(
            run_keys,
            task_keys=keys,
            store=store,
            progress=progress,
            desc=f"evaluate {cfg.agent.name}",
            on_record=write_summary,
        )
    finally:
        runner.close()

    summary = current_summary()
    write_json_atomic(summary_path, summary)
    print(format_table(summary), flush=True)
    _log.info(
        "%d episodes (%d resumed, %d run now); wrote %s and %s", summary["episodes"], resumed,
        summary["episodes"] - resumed, store.path, summary_path,
    )  # fmt: skip
    return summary


EXPERIMENT_OPTIONS = ("experiment", "scale")  # evaluate.py's keys that only experiments read


def experiment_overrides(overrides: Sequence[str]) -> list[str]:
    """The command line's overrides an experiment applies to every row: all but its own.

    Examples:
        >>> experiment_overrides(["experiment=budget", "scale=small", "launcher.workers=2"])
        ['launcher.workers=2']
    """
    return [o for o in overrides if o.split("=", 1)[0].lstrip("+~") not in EXPERIMENT_OPTIONS]


def _run_or_experiment(cfg: DictConfig) -> None:
    """One configuration, or with ``experiment=NAME`` one of the paper's experiments."""
    if cfg.get("experiment") is None:
        run(cfg)
        return
    from hydra.core.hydra_config import HydraConfig

    from mass_rl.experiments import run_experiment

    hydra_cfg = HydraConfig.get()  # the group's choice is the experiment's name
    overrides = experiment_overrides(hydra_cfg.overrides.task)
    name = hydra_cfg.runtime.choices["experiment"]
    run_experiment(name, scale=str(cfg.scale), overrides=overrides)


@hydra.main(version_base="1.3", config_path="configs", config_name="config")
def main(cfg: DictConfig) -> None:
    """Hydra entry point; see the module docstring."""
    exit_on_config_error(_run_or_experiment, cfg)


if __name__ == "__main__":
    main()
