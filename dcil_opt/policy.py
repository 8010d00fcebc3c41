"""The five learned planners of the paper as one module: what the network outputs and how it is
turned into a plan (docs/design.md §5, paper §V "Baselines").

| method     | network output                       | training loss        | correction        |
|------------|--------------------------------------|----------------------|-------------------|
| il         | the full y (ego frame)               | d + speed (+ u term) | none              |
| sl         | the full y (ego frame)               | soft loss            | none              |
| dkm        | sigmoid-bounded controls, unrolled   | d (+ u term)         | none              |
| dkm-corr   | as dkm (the same trained weights)    | d (+ u term)         | at test time only |
| dcil       | sigmoid-bounded controls, unrolled   | soft loss            | training and test |
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import torch
from torch import nn

from .constraints import ControlBounds
from .correction import CorrectionConfig, alpha_vector, complete, correct, generated_completion, generated_correction
from .geometry import into_frame, out_of_frame
from .losses import SoftLossConfig, soft_loss
from .methods import METHODS as CATALOGUE, POLICY_METHODS, PolicyOutput
from .networks import NetworkConfig, PlanningNetwork
from .observation import ObservationSpec
from .ops import TORCH
from .transcription import TrajectoryNLP
from .worlds.base import World

# The catalogue's learned family, by what the network outputs and how it is trained.
METHODS = POLICY_METHODS
TRAJECTORY_METHODS = tuple(m for m in METHODS if CATALOGUE[m].output is PolicyOutput.TRAJECTORY)
SOFT_LOSS_METHODS = tuple(m for m in METHODS if CATALOGUE[m].soft_loss)


@dataclass(frozen=True)
class PolicyConfig:
    method: str
    network: NetworkConfig
    loss: SoftLossConfig = field(default_factory=SoftLossConfig)
    correction: CorrectionConfig = field(default_factory=CorrectionConfig)
    # Which entries of the (normalised) measurement the network sees; None: all of them.
    measurement_inputs: tuple[int, ...] | None = None
    # Whether the network also sees the world's parameter features of p (World.parameter_features),
    # appended to the measurement it sees.
    parameter_features: bool = False
    # The raster and measurement the model was trained on (stored in its checkpoint); None until
    # the trainer attaches it with Policy.attach_observation.
    observation: ObservationSpec | None = None

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"PolicyConfig.method must be one of {METHODS}, got {self.method!r}")
        if not isinstance(self.parameter_features, bool):
            raise ValueError(f"PolicyConfig.parameter_features must be true or false, got {self.parameter_features!r}")

    @property
    def training_loss(self) -> SoftLossConfig:
        """IL, DKM and DKM<= learn d (and the control term; IL also its other states, below) only;
        SL and DCIL the soft loss."""
        if self.method in SOFT_LOSS_METHODS:
            return self.loss
        return replace(self.loss, lambda_g=0.0, lambda_h=0.0)


def regresses_states(method: str) -> bool:
    """IL outputs the states and has no dynamics term in its loss: the state components d leaves
    out (the car's speed) are regressed directly, with unit weight like the position."""
    spec = CATALOGUE[method]
    return spec.output is PolicyOutput.TRAJECTORY and not spec.soft_loss


def output_size(method: str, nlp: TrajectoryNLP) -> int:
    n_x, n_u, horizon = nlp.dynamics.n_x, nlp.dynamics.n_u, nlp.horizon
    return horizon * (n_x + n_u) if method in TRAJECTORY_METHODS else horizon * n_u


def control_box(nlp: TrajectoryNLP) -> tuple[np.ndarray, np.ndarray]:
    """The world's actuator limits, from its ControlBounds group (the sigmoid maps into them)."""
    for group in nlp.groups:
        if isinstance(group, ControlBounds):
            return np.asarray(group.lower, float), np.asarray(group.upper, float)
    raise ValueError("the NLP has no ControlBounds group; sigmoid-bounded controls need one")


def ego_to_world(local_states: torch.Tensor, initial_state: torch.Tensor) -> torch.Tensor:
    """States predicted in the frame of x_init (x forward, y left, heading relative) to the world."""
    heading = initial_state[..., None, 2:3]
    x, y = out_of_frame(local_states[..., 0:1], local_states[..., 1:2], initial_state[..., None, 0:1],
                        initial_state[..., None, 1:2], heading, TORCH)
    rest = local_states[..., 3:]
    return torch.cat([x, y, heading + local_states[..., 2:3], rest], dim=-1)


class Policy(nn.Module):
    """Network plus the method's decoding; ``forward`` returns y ``(B, n_y)`` in the world frame."""

    def __init__(self, world: World, config: PolicyConfig, normalisation: dict[str, np.ndarray]):
        super().__init__()
        self.world, self.nlp, self.config = world, world.nlp(), config
        nlp = self.nlp
        self.network = PlanningNetwork(config.network)
        for name in ("measurement_mean", "measurement_std", "output_scale", "image_scale"):
            self.register_buffer(name, torch.as_tensor(normalisation[name], dtype=torch.float32))
        lower, upper = control_box(nlp)
        self.register_buffer("control_lower", torch.as_tensor(lower, dtype=torch.float32))
        self.register_buffer("control_upper", torch.as_tensor(upper, dtype=torch.float32))
        self.register_buffer("alpha", torch.as_tensor(alpha_vector(nlp, config.correction.alpha), dtype=torch.float32))

    @property
    def method(self) -> str:
        return self.config.method

    @property
    def observation_spec(self) -> ObservationSpec | None:
        """What the network observes (None for a policy whose trainer did not say)."""
        return self.config.observation

    def attach_observation(self, spec: ObservationSpec) -> None:
        """Record the raster and measurement the network was trained on, checked against its shape."""
        network = self.config.network
        if spec.world != self.world.name:
            raise ValueError(f"observation spec: world {spec.world!r}, the policy's is {self.world.name!r}")
        if spec.image_shape != (network.image_channels, network.image_size, network.image_size):
            raise ValueError(f"observation spec: images {spec.image_shape}, the network takes "
                             f"{(network.image_channels, network.image_size, network.image_size)}")
        if len(spec.measurement) != self.measurement_size or spec.measurement_inputs != self.config.measurement_inputs:
            raise ValueError(f"observation spec: measurement {spec.measurement} (inputs {spec.measurement_inputs}), the "
                             f"network was trained on {self.measurement_size} entries (inputs "
                             f"{self.config.measurement_inputs})")
        self.config = replace(self.config, observation=spec)

    def raw_output(self, image: torch.Tensor, measurement: torch.Tensor, p: torch.Tensor) -> torch.Tensor:
        image = image.float() / self.image_scale  # 255 for uint8 rasters, so JSON floats match too
        normalised = (measurement.float() - self.measurement_mean) / self.measurement_std
        if self.config.measurement_inputs is not None:
            normalised = normalised[..., list(self.config.measurement_inputs)]
        if self.config.parameter_features:
            features = self.world.parameter_features(self.nlp.parameters.unpack(p), TORCH)
            normalised = torch.cat([normalised, features.to(normalised.dtype)], dim=-1)
        return self.network(image, normalised)

    @property
    def measurement_size(self) -> int:
        """How many numbers the observation's measurement holds (the network may see fewer)."""
        return int(self.measurement_mean.shape[0])

    def decode(self, raw: torch.Tensor, p: torch.Tensor, correct_now: bool, create_graph: bool) -> torch.Tensor:
        """y from the network's raw output: the method's completion and, if asked, correction."""
        nlp = self.nlp
        initial_state = p[..., nlp.parameters.slice("initial_state")]
        n_x, n_u, horizon = nlp.dynamics.n_x, nlp.dynamics.n_u, nlp.horizon
        if self.method in TRAJECTORY_METHODS:
            raw = raw.to(p.dtype) * self.output_scale.to(p.dtype)
            local = raw[..., : horizon * n_x].reshape(*raw.shape[:-1], horizon, n_x)
            controls = raw[..., horizon * n_x :].reshape(*raw.shape[:-1], horizon, n_u)
            states = torch.cat([initial_state[..., None, :], ego_to_world(local, initial_state)], dim=-2)
            return nlp.variables.join(states, controls, TORCH)
        controls = self.bounded_controls(raw, p.dtype)
        if not correct_now:
            return complete(nlp, initial_state, controls)
        fast = generated_correction(nlp, self.config.correction, p.device)
        if fast is not None:  # the same numbers from generated CasADi functions, no torch graph of the steps
            return generated_completion(fast, controls if create_graph else controls.detach(), p)
        controls = correct(nlp, controls, p, self.config.correction, create_graph=create_graph)
        return complete(nlp, initial_state, controls)

    def bounded_controls(self, raw: torch.Tensor, dtype: torch.dtype = torch.float64) -> torch.Tensor:
        """Controls ``(B, H, n_u)`` inside the actuator box from the raw output of a control method
        (DKM, DKM<=, DCIL): the sigmoid maps each into its [lower, upper]."""
        if self.method in TRAJECTORY_METHODS:
            raise ValueError(f"method {self.method!r} outputs the full y, not controls")
        raw = raw.to(dtype) * self.output_scale.to(dtype)
        lower, upper = self.control_lower.to(dtype), self.control_upper.to(dtype)
        return lower + (upper - lower) * torch.sigmoid(raw.reshape(*raw.shape[:-1], self.nlp.horizon, self.nlp.dynamics.n_u))

    def corrects_in_training(self) -> bool:
        """Trained through the correction (DCIL); DKM<= is a DKM model corrected at test time only."""
        spec = CATALOGUE[self.method]
        return spec.corrects and spec.trained_model == spec.name

    def corrects_at_test(self) -> bool:
        return CATALOGUE[self.method].corrects

    def forward(self, image, measurement, p, training_step: bool = False) -> torch.Tensor:
        correct_now = self.corrects_in_training() if training_step else self.corrects_at_test()
        return self.decode(self.raw_output(image, measurement, p), p, correct_now, create_graph=training_step)

    def loss(self, y_hat: torch.Tensor, y_true: torch.Tensor, p: torch.Tensor):
        return soft_loss(self.nlp, y_hat, y_true, p, self.alpha.to(p.dtype), self.config.training_loss,
                         lambda_x=1.0 if regresses_states(self.method) else 0.0)


def normalisation_from(nlp: TrajectoryNLP, method: str, images: np.ndarray, measurements: np.ndarray,
                       targets: np.ndarray, parameters: np.ndarray) -> dict[str, np.ndarray]:
    """Image scale, measurement mean / std and the output scale (ego-frame spread of the targets
    for IL/SL)."""
    # The image scale: 255 for uint8 images in 0-255 (RGB rasters); 1 for float images and for uint8
    # ones holding only 0 and 1 (occupancy stored compactly), so that training shows the network the
    # values of the float rasters a planner passes. Read chunk by chunk: the images may be a memory
    # map larger than RAM, and an RGB raster shows values above 1 in its first chunk.
    chunks = (images[start:start + 1024] for start in range(0, len(images), 1024))
    rgb = images.dtype == np.uint8 and any(chunk.max(initial=0) > 1 for chunk in chunks)
    std = measurements.std(axis=0)
    normalisation = {"measurement_mean": measurements.mean(axis=0), "measurement_std": np.where(std > 1e-6, std, 1.0),
                     "image_scale": np.array(255.0 if rgb else 1.0)}
    if method in TRAJECTORY_METHODS:
        states, controls = nlp.variables.split(targets)
        initial = parameters[:, nlp.parameters.slice("initial_state")]
        local = world_to_ego(states[:, 1:], initial)
        scale = np.concatenate([np.abs(local).reshape(len(local), -1), np.abs(controls).reshape(len(controls), -1)], 1)
        normalisation["output_scale"] = np.maximum(scale.mean(axis=0), 1e-3)
    else:
        normalisation["output_scale"] = np.ones(output_size(method, nlp))
    return normalisation


def world_to_ego(states: np.ndarray, initial_state: np.ndarray) -> np.ndarray:
    """Inverse of :func:`ego_to_world` in NumPy, for the targets' statistics."""
    heading = initial_state[:, None, 2]
    dx = states[..., 0] - initial_state[:, None, 0]
    dy = states[..., 1] - initial_state[:, None, 1]
    local = np.stack([*into_frame(dx, dy, heading), states[..., 2] - heading], axis=-1)
    return np.concatenate([local, states[..., 3:]], axis=-1)
