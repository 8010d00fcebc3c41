"""Training (paper Algorithm 1) for every learned method from one configuration.

Deterministic on the CPU for a seed: seeded initialisation, a seeded batch order, deterministic
algorithms. The learning rate follows a cosine over the epoch budget, training stops early when the
validation loss has not improved for a while, and the best epoch by validation loss is kept.
Checkpoints (:mod:`dcil_opt.checkpoints`, re-exported here) hold everything needed to rebuild the
planner and the training log; the log's wall-clock entries are the keys that say "time" or
"timing" (:data:`TIMING_KEYS`), everything else in it is the same for the same seed.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from .checkpoints import CHECKPOINT_FORMAT, load_checkpoint, save_checkpoint  # noqa: F401 (re-exported)
from .correction import CorrectionConfig
from .losses import SoftLossConfig, displacement_errors
from .networks import NetworkConfig, NetworkShape
from .policy import Policy, PolicyConfig, normalisation_from, output_size
from .worlds import World

SCHEDULES = ("cosine", "constant")
# Wall-clock entries of the training log (seconds; samples per second): they differ between runs.
TIMING_KEYS = ("epoch_time_s", "timing_samples_per_s")


@dataclass(frozen=True)
class TrainingData:
    """Samples as arrays: images ``(N, C, S, S)``, measurements, parameters p and targets y_GT."""

    images: np.ndarray
    measurements: np.ndarray
    parameters: np.ndarray
    targets: np.ndarray

    def __post_init__(self) -> None:
        n = len(self.images)
        if not n or any(len(a) != n for a in (self.measurements, self.parameters, self.targets)):
            raise ValueError("TrainingData: all arrays need the same, non-zero number of samples")


@dataclass(frozen=True)
class TrainingConfig:
    method: str
    epochs: int = 10
    batch_size: int = 64
    learning_rate: float = 1e-3
    weight_decay: float = 0.0
    seed: int = 0
    loss: SoftLossConfig = field(default_factory=SoftLossConfig)
    correction: CorrectionConfig = field(default_factory=CorrectionConfig)
    network: NetworkShape = field(default_factory=NetworkShape)
    device: str = "cpu"
    progress: bool = True
    measurement_inputs: tuple[int, ...] | None = None  # entries of the measurement the network sees; None: all
    # The network also sees the world's parameter features of p (World.parameter_features: for
    # driving, the lane centre ahead and the distance to the stop line, in the ego frame).
    parameter_features: bool = False
    # "cosine": the learning rate falls from learning_rate to learning_rate * final_learning_rate_fraction
    # over the optimiser steps of all `epochs` (one step per batch); "constant": learning_rate throughout.
    # Cosine rather than ReduceLROnPlateau: it depends on the step count only, so every method runs
    # the same schedule over the same budget, whatever its (small, noisy) validation set says, and
    # early stopping alone reads the validation loss.
    learning_rate_schedule: str = "cosine"
    final_learning_rate_fraction: float = 0.01  # [-], the cosine's last rate over learning_rate
    # Epochs without a lower validation loss before training stops (the best epoch is restored
    # either way); None: train all `epochs`. 10 rarely fires in the 2-15 epochs of the smaller
    # profiles and cuts the paper profile's plateaus.
    early_stopping_patience: int | None = 10

    def __post_init__(self) -> None:
        if type(self.network) is not NetworkShape:
            raise ValueError(f"TrainingConfig.network must be a NetworkShape, got {type(self.network).__name__}")
        for name in ("epochs", "batch_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"TrainingConfig.{name} must be >= 1, got {getattr(self, name)!r}")
        if not self.learning_rate > 0:
            raise ValueError(f"TrainingConfig.learning_rate must be > 0, got {self.learning_rate!r}")
        if self.learning_rate_schedule not in SCHEDULES:
            raise ValueError(f"TrainingConfig.learning_rate_schedule must be one of {SCHEDULES}, "
                             f"got {self.learning_rate_schedule!r}")
        if not 0 <= self.final_learning_rate_fraction <= 1:
            raise ValueError("TrainingConfig.final_learning_rate_fraction must be in [0, 1], "
                             f"got {self.final_learning_rate_fraction!r}")
        patience = self.early_stopping_patience
        if patience is not None and (isinstance(patience, bool) or not isinstance(patience, int) or patience < 1):
            raise ValueError(f"TrainingConfig.early_stopping_patience must be None or an integer >= 1, got {patience!r}")
        if self.measurement_inputs is not None and (
                not self.measurement_inputs or len(set(self.measurement_inputs)) != len(self.measurement_inputs)):
            raise ValueError("TrainingConfig.measurement_inputs must be None or distinct indices, "
                             f"got {self.measurement_inputs!r}")

    def as_record(self) -> dict[str, Any]:
        """The configuration as model keys and results.json hold it: the network's fields flat
        among the others, where they were before the network had its own type (so no key changed)."""
        record: dict[str, Any] = {}
        for name, value in asdict(self).items():
            record.update(value if name == "network" else {name: value})
        return record

    def policy_config(self, world: World, data: TrainingData) -> PolicyConfig:
        size = data.measurements.shape[1]
        inputs = self.measurement_inputs
        if inputs is not None and not all(0 <= i < size for i in inputs):
            raise ValueError(f"TrainingConfig.measurement_inputs {inputs!r}: the measurement has {size} entries")
        features = len(world.parameter_feature_names()) if self.parameter_features else 0
        if self.parameter_features and not features:
            raise ValueError(f"TrainingConfig.parameter_features: the {world.name!r} world offers none")
        network = NetworkConfig(**asdict(self.network), image_channels=data.images.shape[1],
                                image_size=data.images.shape[-1],
                                measurement_size=(size if inputs is None else len(inputs)) + features,
                                output_size=output_size(self.method, world.nlp()))
        return PolicyConfig(self.method, network, self.loss, self.correction,
                            None if inputs is None else tuple(int(i) for i in inputs), self.parameter_features)


def _tensors(data: TrainingData, index: np.ndarray, device: str) -> tuple[torch.Tensor, ...]:
    # Images may be stored compactly (uint8, memory-mapped): only this batch is read, moved to the
    # device as stored (a quarter of the bytes) and made float32 there; the policy then divides by
    # its image scale, so the network sees what it would of float images.
    image = torch.as_tensor(data.images[index], device=device).to(torch.float32)
    return (image, torch.as_tensor(data.measurements[index], dtype=torch.float32, device=device),
            torch.as_tensor(data.parameters[index], dtype=torch.float64, device=device),
            torch.as_tensor(data.targets[index], dtype=torch.float64, device=device))


def evaluate(policy: Policy, data: TrainingData, batch_size: int = 256, device: str = "cpu") -> dict[str, float]:
    """Validation loss and its terms, mean violation per group, the equality residual and the
    open-loop position errors of the plans (ADE / FDE, m)."""
    policy.eval()
    totals: dict[str, float] = {}
    count = 0
    nlp = policy.nlp
    with torch.no_grad():
        for start in range(0, len(data.images), batch_size):
            index = np.arange(start, min(start + batch_size, len(data.images)))
            image, measurement, p, target = _tensors(data, index, device)
            y_hat = policy(image, measurement, p, training_step=False)
            loss, terms = policy.loss(y_hat, target, p)
            g = nlp.inequalities(y_hat, p)
            ade, fde = displacement_errors(nlp, y_hat, target)
            values = {"loss": float(loss), **{k: float(v) for k, v in terms.items()},
                      "equality_residual": float(torch.abs(nlp.equalities(y_hat, p)).max(dim=-1).values.mean()),
                      "ade_m": float(ade.mean()), "fde_m": float(fde.mean())}
            for name, part in nlp.group_slices.items():
                values[f"violation/{name}"] = float(torch.relu(g[..., part]).mean())
            for name, value in values.items():
                totals[name] = totals.get(name, 0.0) + value * len(index)
            count += len(index)
    return {name: value / count for name, value in totals.items()}


def train(world: World, config: TrainingConfig, train_data: TrainingData,
          validation_data: TrainingData) -> tuple[Policy, list[dict[str, float]]]:
    """Train one policy; returns the best-validation policy and the per-epoch log. Deterministic
    algorithms are on while it trains, and the caller's setting is restored afterwards."""
    enabled, warn_only = torch.are_deterministic_algorithms_enabled(), torch.is_deterministic_algorithms_warn_only_enabled()
    torch.use_deterministic_algorithms(True, warn_only=True)
    try:
        return _train(world, config, train_data, validation_data)
    finally:
        torch.use_deterministic_algorithms(enabled, warn_only=warn_only)


def _train(world: World, config: TrainingConfig, train_data: TrainingData,
           validation_data: TrainingData) -> tuple[Policy, list[dict[str, float]]]:
    # No augmentation. Flipping the driving BEV turns right-hand into left-hand traffic. The robot's
    # heading-up occupancy raster could be mirrored left-right exactly, but only together with its
    # world-frame labels: y, x_init's frame, the goal, obstacles and reference states in p reflected
    # about the heading line, heading phi -> 2 phi_0 - phi, omega and theta_goal negated in y, p and
    # the measurement. That is world- and raster-specific knowledge this generic loop does not have
    # (no World method mirrors a sample), and a mirror that misses one block corrupts labels silently.
    torch.manual_seed(config.seed)
    nlp = world.nlp()
    normalisation = normalisation_from(nlp, config.method, train_data.images, train_data.measurements,
                                       train_data.targets, train_data.parameters)
    policy = Policy(world, config.policy_config(world, train_data), normalisation).to(config.device)
    optimiser = torch.optim.Adam(policy.parameters(), lr=config.learning_rate, weight_decay=config.weight_decay)
    size = len(train_data.images)
    steps_per_epoch = size // config.batch_size + (size % config.batch_size >= 2)  # a last batch of one is skipped
    schedule = None
    if config.learning_rate_schedule == "cosine":
        schedule = torch.optim.lr_scheduler.CosineAnnealingLR(
            optimiser, T_max=max(config.epochs * steps_per_epoch, 1),
            eta_min=config.learning_rate * config.final_learning_rate_fraction)
    rng = np.random.default_rng(config.seed)
    log: list[dict[str, float]] = []
    best_state, best_loss, best_epoch = None, np.inf, 0
    epochs = tqdm(range(config.epochs), desc=f"train {config.method}", disable=not config.progress, leave=False)
    for epoch in epochs:
        started = time.perf_counter()
        policy.train()
        order = rng.permutation(size)
        learning_rate = optimiser.param_groups[0]["lr"]
        running, batches, samples = 0.0, 0, 0
        for start in range(0, len(order), config.batch_size):
            index = order[start:start + config.batch_size]
            if len(index) < 2:
                continue  # BatchNorm needs two samples
            image, measurement, p, target = _tensors(train_data, index, config.device)
            y_hat = policy(image, measurement, p, training_step=True)
            loss, _ = policy.loss(y_hat, target, p)
            optimiser.zero_grad()
            loss.backward()
            optimiser.step()
            if schedule is not None:
                schedule.step()
            running, batches, samples = running + float(loss.detach()), batches + 1, samples + len(index)
        training_s = time.perf_counter() - started
        metrics = evaluate(policy, validation_data, device=config.device)
        log.append({"epoch": float(epoch + 1), "train_loss": running / max(batches, 1),
                    "learning_rate": learning_rate,  # of the epoch's first step
                    **{f"val_{k}": v for k, v in metrics.items()},
                    "epoch_time_s": time.perf_counter() - started,  # training and validation
                    "timing_samples_per_s": samples / training_s})  # training steps only
        epochs.set_postfix(val_loss=f"{metrics['loss']:.3f}")
        if metrics["loss"] < best_loss:
            best_loss, best_epoch = metrics["loss"], epoch
            best_state = {k: v.detach().clone() for k, v in policy.state_dict().items()}
        elif config.early_stopping_patience is not None and epoch - best_epoch >= config.early_stopping_patience:
            break
    epochs.close()
    if best_state is not None:
        policy.load_state_dict(best_state)
    policy.eval()
    return policy, log
