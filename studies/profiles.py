"""Profiles (docs/design.md §7): how big the data, images, networks and training runs are."""

from __future__ import annotations

from dataclasses import dataclass, replace

from dcil_opt import WORLDS
from dcil_opt.correction import CorrectionConfig
from dcil_opt.losses import SoftLossConfig
from dcil_opt.observation import ObservationSpec
from dcil_opt.training import TrainingConfig
from sims.datasets import DatasetSpec
from sims.raster import RasterSpec

PROFILES = ("smoke", "default", "paper")

# gamma of the correction. The paper's 1e-3 is stable for the robot, but gradient descent on the
# driving penalty needs gamma < 2 / lambda_max, and the largest eigenvalue of its Hessian in the
# controls [a (m/s^2), delta (rad)] is 1.7e4-1.1e5 on smoke samples: at 1e-3 the five steps
# amplify errors ~1e10-fold (gradient norm 1.4e9 against 7e3 without correction) and training
# diverges. 1e-5 keeps gamma * lambda_max near 1.
CORRECTION_STEP = {"robot": 1e-3, "driving": 1e-5}

# The robot networks of the smaller profiles see [d_goal, theta_goal] of the paper's MRE measurement
# [v, omega, d_goal, theta_goal], not the previous control. With it, the policies trained on the
# default data copy it: the planned first control equals the applied one to three digits, the robot
# crawls (DCIL's mean command 0.13 m/s against the expert's 0.65-0.83) and DCIL reached no goal of
# the six closed-loop episodes (3 collisions); without it, 3 of 6 (IL and DKM: 4 of 6). The previous
# control still enters the plan through p (the rate bounds the correction enforces). The paper
# profile keeps the paper's measurement.
ROBOT_MEASUREMENT_INPUTS = {"smoke": (2, 3), "default": (2, 3), "paper": None}


@dataclass(frozen=True)
class TrainingSetup:
    dataset: DatasetSpec
    training: TrainingConfig


def _raster(world: str, size: int) -> RasterSpec:
    """The paper's field of view (12.8 m robot-centred; 38.4 m driving, ego 40/192 up) at ``size`` px."""
    if world == "robot":
        return RasterSpec(size_px=size, px_per_m=size / 12.8)
    return RasterSpec(size_px=size, px_per_m=size / 38.4, ego_row=size * (1 - 40 / 192))


def training_setup(world: str, method: str, profile: str, seed: int = 0, device: str = "cpu") -> TrainingSetup:
    """Data set and training configuration of a world, method and profile."""
    if profile not in PROFILES:
        raise ValueError(f"unknown profile {profile!r}; expected one of {PROFILES}")
    if world == "robot":
        loss = SoftLossConfig(lambda_g=0.5, lambda_h=0.5)  # paper MRE
        network = dict(encoder="lenet", measurement_hidden=None, measurement_inputs=ROBOT_MEASUREMENT_INPUTS[profile])
        # default: many episodes sampled sparsely. With 40 episodes every 2nd step (2.9k samples), or
        # 120 every step (23k), the validation loss was lowest after 1-6 epochs (memorised scenes)
        # and DCIL reached 12 / 15 of 20 unseen goals with 5 / 3 collisions; 600 every 5th step
        # (24k) kept improving to epoch 6 and, with the final approach labelled, reached 20 / 20.
        sizes = {"smoke": (6, 3, 48, 3), "default": (600, 5, 64, 15), "paper": (838, 1, 128, 100)}
    elif world == "driving":
        loss = SoftLossConfig(lambda_g=5.0, lambda_h=5.0, lambda_u=1.0)  # paper SDE
        network = dict(encoder="resnet", measurement_hidden=64)
        sizes = {"smoke": (3, 4, 48, 3), "default": (12, 2, 96, 10), "paper": (120, 1, 192, 50)}
    else:
        raise ValueError(f"unknown world {world!r}; expected 'robot' or 'driving'")
    episodes, sample_every, image_px, epochs = sizes[profile]
    if world == "driving":
        network.update(resnet_width=64, resnet_blocks=(2, 2, 2, 2)) if profile == "paper" else network.update(
            resnet_width=8 if profile == "smoke" else 16, resnet_blocks=(1, 1, 1, 1))
    # The robot's last H·dt before its goal is labelled by the expert continued past it; without it
    # the learners circled within 1-3 m of goals they never saw approached. Driving: not measured.
    dataset = DatasetSpec(world, n_episodes=episodes, seed=seed, sample_every=sample_every,
                          route_length_m=80.0 if profile == "smoke" else 200.0, raster=_raster(world, image_px),
                          label_tail=world == "robot")
    batch_size = 16 if profile == "smoke" else 64  # smoke data sets hold a few dozen samples
    training = TrainingConfig(method, epochs=epochs, batch_size=batch_size, learning_rate=1e-3, seed=seed, loss=loss,
                              correction=CorrectionConfig(step_size=CORRECTION_STEP[world], n_steps=5), device=device,
                              **network)
    return TrainingSetup(dataset, training)


def observation_spec(setup: TrainingSetup) -> ObservationSpec:
    """What a model trained on ``setup`` observes: its data set's raster and the measurement entries
    its network sees. Stored in the checkpoint; planners and the simulator take it from there."""
    raster = setup.dataset.raster_spec
    world = WORLDS[setup.dataset.world]()
    return world.observation_spec(raster.size_px, raster.px_per_m, raster.ego_pixel[0],
                                  setup.training.measurement_inputs)


def with_norm(setup: TrainingSetup, norm: str) -> TrainingSetup:
    """The same setup with the soft loss' norm replaced (the loss ablation)."""
    return replace(setup, training=replace(setup.training, loss=replace(setup.training.loss, norm=norm)))
