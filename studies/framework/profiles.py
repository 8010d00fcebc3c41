"""Profiles (docs/design.md §7): how big the data, images, networks and training runs are."""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

from dcil_opt.correction import CorrectionConfig
from dcil_opt.observation import ObservationSpec
from dcil_opt.training import TrainingConfig
from sims.datasets import DatasetSpec
from sims.on_policy import OnPolicyEpisodes

from ..worlds import study_world

PROFILES = ("smoke", "default", "paper")


@dataclass(frozen=True)
class DaggerStage:
    """DAgger after the first training, in ``rounds`` iterations: in round k the model of the
    stage before (the first model in round 1) drives ``episodes`` more data episodes in its own
    closed loop, the clean expert labels every state it reaches, and the method is trained again,
    from scratch, on the expert episodes plus every round's episodes so far."""

    episodes: int  # on-policy episodes per round
    expert_share: float = 0.0  # β: probability that a step of those episodes executes the expert's control
    drop_repeats: bool = False  # keep a stuck learner's repeated sample once (sims.on_policy.OnPolicyEpisodes)
    rounds: int = 1

    def __post_init__(self) -> None:
        # Checked here too, not only by OnPolicyEpisodes: a dry run never builds that.
        for name in ("episodes", "rounds"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"DaggerStage.{name} must be an integer >= 1, got {value!r}")
        if not 0.0 <= self.expert_share < 1.0:
            raise ValueError(f"DaggerStage.expert_share must be in [0, 1), got {self.expert_share!r}")
        if not isinstance(self.drop_repeats, bool):
            raise ValueError(f"DaggerStage.drop_repeats must be a bool, got {self.drop_repeats!r}")


def dagger_stage_name(round_: int) -> str:
    """The name of DAgger round ``round_``'s model in logs, estimates and diagnose's labels:
    ``dagger`` for the first round, ``dagger2``, ``dagger3``, ... after it."""
    return "dagger" if round_ == 1 else f"dagger{round_}"


@dataclass(frozen=True)
class TrainingSetup:
    """What makes one trained model: its data set, its training, and an optional DAgger stage."""

    dataset: DatasetSpec
    training: TrainingConfig
    dagger: DaggerStage | None = None

    @property
    def first_stage(self) -> TrainingSetup:
        """The setup of the model trained on the expert's data alone (the whole setup without DAgger)."""
        return replace(self, dagger=None)

    @property
    def dagger_rounds(self) -> int:
        """How many DAgger rounds follow the first stage (0: none)."""
        return 0 if self.dagger is None else self.dagger.rounds

    def dagger_round(self, driver_keys: Sequence[str], driver: str | None = None) -> TrainingSetup:
        """The setup of DAgger round ``len(driver_keys)``: the model of cache key
        ``driver_keys[j]`` (the first stage's, then each round's) drives round j + 1's episodes;
        with ``driver``, that method's models of those keys drive them instead (``studies.tools.diagnose
        --dagger-driver``: whose states, not whose model)."""
        if self.dagger is None:
            raise ValueError("TrainingSetup.dagger: this setup has no DAgger stage")
        if not 1 <= len(driver_keys) <= self.dagger.rounds:
            raise ValueError(f"TrainingSetup.dagger_round: {len(driver_keys)} driving models for a DAgger stage of "
                             f"{self.dagger.rounds} round(s)")
        rounds = tuple(OnPolicyEpisodes(driver or self.training.method, key, self.dagger.episodes,
                                        self.dagger.expert_share, self.dagger.drop_repeats) for key in driver_keys)
        return TrainingSetup(replace(self.dataset, on_policy=rounds[-1], previous_rounds=rounds[:-1]), self.training)


def training_setup(world: str, method: str, profile: str, seed: int = 0, device: str = "cpu") -> TrainingSetup:
    """Data set and training configuration of a world, method and profile (the sizes, loss and
    network are the world's suite's, ``studies.worlds``)."""
    if profile not in PROFILES:
        raise ValueError(f"unknown profile {profile!r}; expected one of {PROFILES}")
    suite = study_world(world)
    sizes = suite.sizes[profile]
    dataset = DatasetSpec(world, n_episodes=sizes.episodes, seed=seed, sample_every=sizes.sample_every,
                          raster=suite.raster(sizes.image_px), **suite.dataset_fields(profile))
    batch_size = 16 if profile == "smoke" else 64  # smoke data sets hold a few dozen samples
    training = TrainingConfig(method, epochs=sizes.epochs, batch_size=batch_size, learning_rate=1e-3, seed=seed,
                              loss=suite.loss, correction=CorrectionConfig(step_size=suite.correction_step, n_steps=5),
                              device=device, **suite.network(profile))
    dagger = DaggerStage(sizes.dagger_episodes, rounds=sizes.dagger_rounds) if sizes.dagger_episodes else None
    return TrainingSetup(dataset, training, dagger)


def observation_spec(setup: TrainingSetup) -> ObservationSpec:
    """What a model trained on ``setup`` observes: its data set's raster and the measurement entries
    its network sees. Stored in the checkpoint; planners and the simulator take it from there."""
    raster = setup.dataset.raster_spec
    world = study_world(setup.dataset.world).sim.structure()
    return world.observation_spec(raster.size_px, raster.px_per_m, raster.ego_pixel[0],
                                  setup.training.measurement_inputs)


def with_norm(setup: TrainingSetup, norm: str) -> TrainingSetup:
    """The same setup with the soft loss' norm replaced (the loss ablation)."""
    return replace(setup, training=replace(setup.training, loss=replace(setup.training.loss, norm=norm)))
