"""Expert demonstrations as training samples, cached by content hash.

A sample is one planning step of an expert rollout: the NLP parameters p (the constraints the
planner sees), the measurement, and the ground-truth future y_GT (the expert's states every
planner dt for H steps, and its controls at those instants). Images are not stored: they are
rendered on the fly from the stored scene by the world's suite (robot: the episode's obstacles and
the sample's pose; driving: the route, the arclength and the time), so a data set stays small.

Files are keyed by a SHA-256 of everything that made them (the spec and the format version),
written atomically, and verified on load by the hash of their content; a corrupt or partial file
is rebuilt.
"""

from __future__ import annotations

import copy
import hashlib
import json
import zipfile
from dataclasses import asdict, dataclass, field, replace
from functools import lru_cache, partial
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from dcil_opt import NUMPY
from dcil_opt.atomic import atomic_path, file_lock, file_sha256, write_atomic

from .environment import Environment, Outcome
from .on_policy import LearnerInTheLoop, OnPolicyEpisodes
from .perturbation import ControlPerturbation, PerturbedExpert, expert_future
from .raster import RasterSpec
from .simulator import Controller, Decision, SimulatorConfig, run_episode
from .trackers import tracker_settings
from .worlds import SIM_WORLDS

# 2: training images stored as uint8 (no data set or image file of format 1 is reused); 3: the
# labels hold the controls that take effect (Environment.effective_control); 4: the simulator
# integrates them too (a car's brake held at a standstill no longer reverses it).
FORMAT_VERSION = 4
SPLIT_FRACTIONS = (10 / 12, 1 / 12, 1 / 12)  # paper: 83.3 / 8.3 / 8.3 %, by episode
# Fields added to DatasetSpec after FORMAT_VERSION 2, with their defaults: a field enters the cache
# key only when it differs from its default, so the data sets cached before it stay valid.
_KEYED_WHEN_SET: dict[str, Any] = {"on_policy": None, "previous_rounds": ()}
# Builds the learner of a data set's on-policy episodes (the studies load it from their cache).
LearnerFactory = Callable[[OnPolicyEpisodes], Controller]


@dataclass(frozen=True)
class DatasetSpec:
    """Everything that determines a data set (its hash is the cache key)."""

    world: str  # a world of sims.worlds.SIM_WORLDS
    n_episodes: int
    seed: int = 0
    sample_every: int = 1  # simulator steps between samples
    # How the world draws its episodes: an instance of its suite's episode_config_type (robot:
    # RobotEpisodeConfig; driving: DrivingDataEpisodes; parking: ParkingEpisodeConfig); None: its defaults.
    episode_config: Any = None
    raster: RasterSpec | None = None  # None: the world's default raster
    # Noise on the executed control while collecting, and which future is the label (DART).
    perturbation: ControlPerturbation = field(default_factory=ControlPerturbation)
    # Label the last H·dt of each episode with the clean expert's roll-out continued past its end.
    label_tail: bool = False
    # DAgger: episodes driven by a trained model, after the n_episodes expert ones (sims.on_policy).
    on_policy: OnPolicyEpisodes | None = None
    # DAgger's earlier rounds, in order: their episodes come after the expert's and before
    # on_policy's (each round aggregates every earlier round's data with its own).
    previous_rounds: tuple[OnPolicyEpisodes, ...] = ()

    def __post_init__(self) -> None:
        if self.world not in SIM_WORLDS:
            raise ValueError(f"DatasetSpec.world must be one of {', '.join(map(repr, SIM_WORLDS))}, got {self.world!r}")
        suite = SIM_WORLDS[self.world]
        if self.episode_config is None:
            object.__setattr__(self, "episode_config", suite.episode_config_type())
        elif type(self.episode_config) is not suite.episode_config_type:
            raise ValueError(f"DatasetSpec.episode_config of a {self.world} data set must be a "
                             f"{suite.episode_config_type.__name__}, got {type(self.episode_config).__name__}")
        suite.check_dataset_spec(self)
        object.__setattr__(self, "previous_rounds", tuple(self.previous_rounds))
        if self.previous_rounds and self.on_policy is None:
            raise ValueError("DatasetSpec.previous_rounds: earlier DAgger rounds need on_policy, the newest round")
        if not all(isinstance(r, OnPolicyEpisodes) for r in self.previous_rounds):
            raise ValueError(f"DatasetSpec.previous_rounds must hold OnPolicyEpisodes, got {self.previous_rounds!r}")
        for name, minimum in (("n_episodes", 1), ("sample_every", 1)):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
                raise ValueError(f"DatasetSpec.{name} must be an integer >= {minimum}, got {value!r}")

    @property
    def rounds(self) -> tuple[OnPolicyEpisodes, ...]:
        """The on-policy rounds, oldest first (the last is ``on_policy``); empty without DAgger."""
        return self.previous_rounds + ((self.on_policy,) if self.on_policy is not None else ())

    @property
    def total_episodes(self) -> int:
        """The expert episodes and the on-policy ones after them."""
        return self.n_episodes + sum(r.n_episodes for r in self.rounds)

    def round_of(self, episode: int) -> OnPolicyEpisodes | None:
        """The on-policy round episode ``episode`` belongs to; None for an expert episode."""
        end = self.n_episodes
        if episode < end:
            return None
        for round_ in self.rounds:
            end += round_.n_episodes
            if episode < end:
                return round_
        raise ValueError(f"DatasetSpec: episode {episode} is past the data set's {self.total_episodes} episodes")

    @property
    def predecessor(self) -> DatasetSpec | None:
        """The data set without the newest on-policy round (None without one): its episodes are
        this one's first, the same by seed, so a cached predecessor is extended, not rebuilt."""
        if self.on_policy is None:
            return None
        earlier = self.previous_rounds
        return replace(self, on_policy=earlier[-1] if earlier else None, previous_rounds=earlier[:-1])

    @property
    def raster_spec(self) -> RasterSpec:
        return self.raster or SIM_WORLDS[self.world].default_raster

    def key(self) -> str:
        fields = {name: value for name, value in asdict(self).items() if name != "episode_config"
                  and (name not in _KEYED_WHEN_SET or _differs(value, _KEYED_WHEN_SET[name]))}
        fields.update(_episode_key_fields(self))
        content = {"format": FORMAT_VERSION, "spec": fields}
        extras = SIM_WORLDS[self.world].dataset_key_extras(self)
        if extras:  # e.g. the driving towns' layout parameters
            content["world"] = extras
        if self.on_policy is not None:  # the learner's closed loop runs through the world's tracker
            content["tracker"] = tracker_settings(SIM_WORLDS[self.world].tracker())
            for round_, plain in zip(self.rounds, [*fields.get("previous_rounds", ()), fields["on_policy"]]):
                if not round_.drop_repeats:  # added after format 4: the sets cached before keep their keys
                    del plain["drop_repeats"]
        text = json.dumps(content, sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:20]


def _episode_key_fields(spec: DatasetSpec) -> dict[str, Any]:
    """The key's entries for the spec's episode configuration. Before each world had its own
    configuration type, every data set's key held the robot's and the driving world's fields
    side by side, the other world's at their defaults; those two worlds' defaults
    (``SimWorld.keyed_in_every_dataset``) are keyed that way still, so no cached data set changes key."""
    fields: dict[str, Any] = {}
    for suite in SIM_WORLDS.values():
        if suite.keyed_in_every_dataset and suite.name != spec.world:
            fields.update(suite.episode_key_fields(suite.episode_config_type()))
    fields.update(SIM_WORLDS[spec.world].episode_key_fields(spec.episode_config))
    return fields


def _differs(value: Any, default: Any) -> bool:
    return (tuple(value) if isinstance(value, (list, tuple)) else value) != default


class _Recorder:
    """Wraps an expert: stores the NLP parameters and measurement it acted on at every step, and a
    copy of the environment there (to continue the clean expert from any recorded state)."""

    def __init__(self, expert: PerturbedExpert | LearnerInTheLoop):
        self.expert = expert
        self.parameters: list[np.ndarray] = []
        self.measurements: list[np.ndarray] = []
        self.scene: list[float] = []  # driving: arclength at each step
        self.environments: list[Environment] = []

    def reset(self, env: Environment) -> None:
        self.expert.reset(env)

    def act(self, env: Environment, state, previous_control, time_s) -> Decision:
        instance = env.instance(state, previous_control, time_s)
        self.parameters.append(instance.parameter_vector)
        self.measurements.append(instance.observation.measurement)
        self.scene.append(getattr(env, "arclength", 0.0))
        self.environments.append(copy.copy(env))
        return self.expert.act(env, state, previous_control, time_s)


def _episode(spec: DatasetSpec, i: int,
             learner: LearnerFactory | None = None) -> tuple[Environment, PerturbedExpert | LearnerInTheLoop]:
    """(environment, driver) of episode ``i``, seeded from the spec: the perturbed expert, or for
    an on-policy episode (``i >= n_episodes``) the learner with the clean expert beside it."""
    suite = SIM_WORLDS[spec.world]
    env, expert = suite.data_episode(spec, i)
    seed = spec.seed * 15_485_863 + i
    round_ = spec.round_of(i)
    if round_ is None:
        return env, PerturbedExpert(expert, spec.perturbation, seed=seed)
    if learner is None:
        raise ValueError(f"DatasetSpec.on_policy: episode {i} is on-policy; building it needs the learner's factory")
    return env, LearnerInTheLoop(suite.label_expert(spec, i), learner(round_), round_.expert_share, seed)


def _rollout_samples(env: Environment, expert: PerturbedExpert | LearnerInTheLoop, keep_every: int = 1,
                     label_tail: bool = False, drop_repeats: bool = False) -> dict[str, np.ndarray] | None:
    """The samples of one episode (every ``keep_every``-th step), or None if it failed and its
    driver keeps only successful ones (an expert's).

    A sample's label is the expert's next H planner steps. The executed episode holds them only up
    to H·dt before its end; with ``label_tail`` the last steps are labelled too, by the clean
    expert's roll-out continued past the end (otherwise a learner never sees the final approach).
    A learner's episode is labelled by the clean expert's roll-outs alone, at every step; with
    ``drop_repeats`` a sample equal to the previous one kept (a learner stuck in an unchanged
    scene) is left out.
    """
    recorder = _Recorder(expert)
    config = SimulatorConfig()
    record = run_episode(env, recorder, config)
    if record.outcome is not Outcome.GOAL and not expert.keeps_failed_episodes:
        return None  # only successful demonstrations are imitated
    world = env.world
    stride = int(round(world.dt / env.sim_dt))
    if abs(stride * env.sim_dt - world.dt) > 1e-9:
        raise ValueError(f"planner dt {world.dt} s is not a multiple of the simulator step {env.sim_dt} s")
    states = np.vstack([np.array([s.state for s in record.steps]), record.final_state[None]])
    applied = np.array([s.control for s in record.steps])  # what the actuators were given
    # The labels' controls are those that took effect (a brake held at a standstill did not).
    controls = np.array([env.effective_control(s.state, u) for s, u in zip(record.steps, applied)])
    complete = len(record.steps) + 1 - world.horizon * stride  # steps whose executed future is complete
    whole = label_tail or expert.keeps_failed_episodes
    kept = np.arange(0, len(record.steps) if whole else complete, keep_every)
    if drop_repeats:
        kept = _without_repeats(kept, recorder.parameters, recorder.measurements)
    if kept.size == 0:
        return None
    offsets = stride * np.arange(world.horizon + 1)
    # DART and DAgger label every sample with the clean expert's roll-out from the state reached.
    executed = kept[kept < complete] if not expert.labels_from_expert else kept[:0]
    future_states, future_controls = [states[executed[:, None] + offsets]], [controls[executed[:, None] + offsets[:-1]]]
    for i in kept[len(executed):]:
        rolled_states, rolled_controls = expert_future(
            recorder.environments[i], expert.snapshots[i], states[i], applied[i - 1] if i else env.initial_control(),
            i * env.sim_dt, world.horizon * stride, config.integration_dt)
        future_states.append(rolled_states[offsets][None])
        future_controls.append(rolled_controls[offsets[:-1]][None])
    nlp = world.nlp()
    return {
        "parameters": np.array(recorder.parameters)[kept],
        "measurements": np.array(recorder.measurements)[kept],
        "targets": nlp.variables.join(np.concatenate(future_states), np.concatenate(future_controls), NUMPY),
        "arclength": np.array(recorder.scene)[kept],
        "time_s": kept * env.sim_dt,
    }


# Two samples whose p and measurement differ by less than this (m, rad, m/s, ...) are the same sample.
REPEAT_TOLERANCE = 1e-6


def _without_repeats(kept: np.ndarray, parameters: Sequence[np.ndarray], measurements: Sequence[np.ndarray]) -> np.ndarray:
    """The steps of ``kept`` whose p or measurement differs from the previous step kept."""
    distinct: list[int] = []
    for i in kept:
        j = distinct[-1] if distinct else None
        if j is None or not (np.allclose(parameters[i], parameters[j], rtol=0.0, atol=REPEAT_TOLERANCE)
                             and np.allclose(measurements[i], measurements[j], rtol=0.0, atol=REPEAT_TOLERANCE)):
            distinct.append(int(i))
    return np.array(distinct, dtype=int)


class Dataset:
    """Samples of one split, loaded from the cached arrays; images rendered on demand."""

    def __init__(self, spec: DatasetSpec, arrays: dict[str, np.ndarray], episode_ids: np.ndarray, key: str):
        self.spec, self.key = spec, key
        mask = np.isin(arrays["episode"], episode_ids)
        self._arrays = {name: value[mask] for name, value in arrays.items() if value.shape[:1] == mask.shape}
        self._suite = SIM_WORLDS[spec.world]
        # The world's per-episode scene arrays (e.g. the robot's obstacles), with their offsets.
        self._scenes = {name: (arrays[name], arrays[offsets]) for name, (offsets, _) in self._suite.scene_arrays.items()}

    def __len__(self) -> int:
        return int(self._arrays["parameters"].shape[0])

    @property
    def parameters(self) -> np.ndarray:
        return self._arrays["parameters"]

    @property
    def targets(self) -> np.ndarray:
        return self._arrays["targets"]

    @property
    def measurements(self) -> np.ndarray:
        return self._arrays["measurements"]

    @property
    def episodes(self) -> np.ndarray:
        return self._arrays["episode"]

    @property
    def image_shape(self) -> tuple[int, int, int]:
        """``(channels, size, size)`` of :meth:`image`: occupancy 1 channel, BEV 3 (RGB)."""
        size = self.spec.raster_spec.size_px
        return self._suite.structure().image_channels, size, size

    def image(self, index: int) -> np.ndarray:
        """The sample's raster ``(C, S, S)`` uint8, rendered from the stored scene: occupancy 0/1
        (robot) or RGB 0-255 (driving). uint8 is the training images' storage (a quarter of the
        robot's float32 raster, exactly); they become float32 batch by batch for the network."""
        p = self.parameters[index]
        state = p[self._suite.structure().nlp().parameters.slice("initial_state")]
        episode = int(self.episodes[index])
        return self._suite.sample_image(self.spec, episode, self.episode_scene(episode),
                                        float(self._arrays["arclength"][index]), float(self._arrays["time_s"][index]),
                                        state)

    def episode_scene(self, episode: int) -> dict[str, np.ndarray]:
        """The world's stored scene arrays of ``episode`` (e.g. the robot's obstacles; none for driving)."""
        return {name: values[offsets[episode]:offsets[episode + 1]] for name, (values, offsets) in self._scenes.items()}



@dataclass(frozen=True)
class DatasetSplits:
    train: Dataset
    validation: Dataset
    test: Dataset
    key: str
    cache_hit: bool


def split_episodes(episode_ids: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Shuffle episodes and split 83.3 / 8.3 / 8.3 %, keeping at least one episode in each split
    when there are three or more."""
    ids = np.random.default_rng(seed).permutation(np.unique(episode_ids))
    n = len(ids)
    n_val = n_test = max(1, round(n * SPLIT_FRACTIONS[1])) if n >= 3 else 0
    n_train = n - n_val - n_test
    return ids[:n_train], ids[n_train:n_train + n_val], ids[n_train + n_val:]


EpisodeMap = Callable[[Callable[[int], Any], Sequence[int]], list]


def build_dataset(spec: DatasetSpec, cache_dir: str | Path, progress: Callable[[int, int], None] | None = None,
                  map_episodes: EpisodeMap | None = None, learner: LearnerFactory | None = None) -> DatasetSplits:
    """Load the data set from the cache, or roll the experts out and store it. ``map_episodes``
    maps a function over the episode indices and returns the results in order (e.g. a study's
    executor, in parallel); None runs them here one after another, reporting ``progress``. Every
    episode is seeded from the spec and its index alone, so the data set is the same either way.
    ``learner`` (picklable) builds the driver of the spec's on-policy episodes, if it has any."""
    key = spec.key()
    arrays, hit = _arrays(spec, Path(cache_dir), progress, map_episodes, learner)
    if arrays["parameters"].shape[0] == 0:
        raise ValueError(f"data set {key}: no expert episode reached its goal; nothing to learn from")
    train, validation, test = split_episodes(arrays["episode"], spec.seed)
    make = lambda ids: Dataset(spec, arrays, ids, key)  # noqa: E731
    return DatasetSplits(make(train), make(validation), make(test), key, hit)


def cached_split(spec: DatasetSpec, cache_dir: str | Path, episode_ids: Sequence[int]) -> Dataset:
    """The samples of episodes ``episode_ids`` of a data set already in the cache (e.g. a split,
    rebuilt in a worker process from ``np.unique(split.episodes)``); loaded once per process."""
    arrays = _cached_arrays(spec, str(cache_dir))
    return Dataset(spec, arrays, np.asarray(episode_ids), spec.key())


@lru_cache(maxsize=4)
def _cached_arrays(spec: DatasetSpec, cache_dir: str) -> dict[str, np.ndarray]:
    arrays = _load_verified(Path(cache_dir), spec.key(), spec.world)
    if arrays is None:
        raise FileNotFoundError(f"data set {spec.key()} is not (or no longer) in the cache {cache_dir!r}")
    return arrays


def episode_samples(spec: DatasetSpec, i: int, learner: LearnerFactory | None = None
                    ) -> tuple[dict[str, np.ndarray] | None, dict[str, np.ndarray]]:
    """Episode ``i`` of the data set rolled out: its samples (None when an expert's episode did not
    reach the goal; a learner's are kept whatever its outcome) and the world's scene arrays of it
    (kept either way). ``learner`` builds the driver of an on-policy episode."""
    env, expert = _episode(spec, i, learner)
    round_ = spec.round_of(i)
    drop_repeats = round_ is not None and round_.drop_repeats
    samples = _rollout_samples(env, expert, spec.sample_every, spec.label_tail, drop_repeats)
    return samples, SIM_WORLDS[spec.world].episode_scene(env)


def _arrays(spec: DatasetSpec, cache_dir: Path, progress, map_episodes: EpisodeMap | None,
            learner: LearnerFactory | None) -> tuple[dict[str, np.ndarray], bool]:
    """The data set's arrays from the cache (and True), or built and stored (False). A data set
    with an on-policy round extends its predecessor's arrays (loaded, or built and stored first)
    by that round's episodes alone: every earlier episode is the same by its seed, and the
    roll-outs are what costs."""
    arrays = _load_verified(cache_dir, spec.key(), spec.world)
    if arrays is not None:
        return arrays, True
    base = None
    if spec.predecessor is not None:
        base, _ = _arrays(spec.predecessor, cache_dir, progress, map_episodes, learner)
        if base["parameters"].shape[0] == 0:  # no sample before this round: nothing to extend
            base = None
    # Two processes on one cache (two studies at once) roll a data set out once: the second waits
    # here and then finds it stored.
    with file_lock(cache_dir / "locks" / f"dataset-{spec.key()}.lock"):
        arrays = _load_verified(cache_dir, spec.key(), spec.world)
        if arrays is not None:
            return arrays, True
        arrays = _build_arrays(spec, progress, map_episodes, learner, base)
        _store(cache_dir, spec.key(), arrays)
    return arrays, False


def _build_arrays(spec: DatasetSpec, progress, map_episodes: EpisodeMap | None, learner: LearnerFactory | None,
                  base: dict[str, np.ndarray] | None = None) -> dict[str, np.ndarray]:
    """Roll out the data set's episodes, or with ``base`` (its predecessor's arrays) only those
    of its newest round, and assemble the arrays."""
    first = 0 if base is None else spec.total_episodes - spec.on_policy.n_episodes
    episodes = list(range(first, spec.total_episodes))
    run = partial(episode_samples, spec, learner=learner)  # picklable, for executors
    if map_episodes is not None:
        results = map_episodes(run, episodes)
    else:
        results = []
        for i in episodes:
            results.append(run(i))
            if progress is not None:
                progress(len(results), len(episodes))
    scenes = SIM_WORLDS[spec.world].scene_arrays
    chunks, parts = [], {name: [scene[name] for _, scene in results] for name in scenes}
    if base is not None:
        chunks.append({name: value for name, value in base.items()
                       if name not in scenes and name not in {offsets for offsets, _ in scenes.values()}})
        for name, (offsets_name, _) in scenes.items():
            offsets = base[offsets_name]
            parts[name][:0] = [base[name][offsets[k]:offsets[k + 1]] for k in range(len(offsets) - 1)]
    for i, (chunk, _) in zip(episodes, results):
        if chunk is not None:
            chunk["episode"] = np.full(len(chunk["parameters"]), i)
            chunks.append(chunk)
    if not chunks:
        return {"parameters": np.zeros((0, 0)), "episode": np.zeros(0, int)}
    arrays = {name: np.concatenate([c[name] for c in chunks]) for name in chunks[0]}
    for name, (offsets_name, width) in scenes.items():  # every episode's, the failed ones' too
        arrays[name] = np.vstack(parts[name]) if parts[name] else np.zeros((0, width))
        arrays[offsets_name] = np.cumsum([0] + [len(part) for part in parts[name]])
    return arrays


def _store(cache_dir: Path, key: str, arrays: dict[str, np.ndarray]) -> None:
    data_path = cache_dir / f"dataset-{key}.npz"
    # A file object: np.savez would append ".npz" to a file name.
    with atomic_path(data_path) as temporary, open(temporary, "wb") as stream:
        np.savez(stream, **arrays)
    meta = {"key": key, "sha256": file_sha256(data_path), "samples": int(arrays["parameters"].shape[0])}
    write_atomic(cache_dir / f"dataset-{key}.json", json.dumps(meta))


def _load_verified(cache_dir: Path, key: str, world: str) -> dict[str, np.ndarray] | None:
    """The arrays of a cache entry, or None (rebuild) when it is missing, partial, corrupt, or
    holds arrays that are not a data set of ``world``'s NLP (another width, ragged lengths)."""
    data_path, meta_path = cache_dir / f"dataset-{key}.npz", cache_dir / f"dataset-{key}.json"
    try:
        meta = json.loads(meta_path.read_text())
        if not isinstance(meta, dict) or meta.get("sha256") != file_sha256(data_path):
            return None  # corrupt or partial: rebuild
        with np.load(data_path, allow_pickle=False) as archive:
            arrays = {name: archive[name] for name in archive.files}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return None
    return arrays if _fits(arrays, world) else None


def _fits(arrays: dict[str, np.ndarray], world: str) -> bool:
    """Whether ``arrays`` have the layout :func:`_build_arrays` writes for ``world``."""
    if "parameters" not in arrays or "episode" not in arrays:
        return False
    n = arrays["parameters"].shape[0]
    if n == 0:
        return arrays["episode"].shape == (0,)  # an empty data set (no expert reached its goal)
    suite = SIM_WORLDS[world]
    structure = suite.structure()
    nlp = structure.nlp()
    widths = {"parameters": nlp.parameters.size, "targets": nlp.variables.size,
              "measurements": len(structure.measurement_names), "arclength": 0, "time_s": 0, "episode": 0}
    for name, width in widths.items():
        array = arrays.get(name)
        if array is None or array.dtype.kind not in "fiu" or array.shape != ((n, width) if width else (n,)):
            return False
    for name, (offsets_name, width) in suite.scene_arrays.items():  # every sample's episode has its scene
        values, offsets = arrays.get(name), arrays.get(offsets_name)
        if values is None or offsets is None or values.ndim != 2 or values.shape[1:] != (width,) \
                or offsets.ndim != 1 or offsets.dtype.kind not in "iu" or offsets[-1] != len(values) \
                or np.any(np.diff(offsets) < 0) or arrays["episode"].max() >= len(offsets) - 1:
            return False
    return True
