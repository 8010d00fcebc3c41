"""Checkpoints: a trained policy as plain data and tensors, loaded with ``torch.load(weights_only=True)``.

A checkpoint holds the world's structure, the policy configuration, the observation spec, the
normalisation and the training log as dictionaries, lists, strings and numbers, and the weights as
tensors, so loading one needs no class of this package and unpickles nothing else:
``weights_only=True`` refuses any other object, so a file crafted to run code on load is an error,
not a program. The layout is checked before anything is allocated (the configured network is
built on torch's ``meta`` device and its tensor shapes compared with the stored ones), so a
tampered file cannot ask for a network of terabytes either, and a digest over the whole content
(plain parts and tensor bytes) is checked first, so a damaged byte inside a tensor is refused
rather than loaded as other weights.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import json
import pickle
from pathlib import Path
from typing import Any, Mapping

import torch

from .atomic import write_atomic
from .correction import CorrectionConfig
from .limits import LIMITS
from .losses import SoftLossConfig
from .networks import NetworkConfig
from .observation import ObservationSpec
from .policy import Policy, PolicyConfig
from .worlds import WORLDS, World

# 2: the observation spec (raster, measurement) is stored beside the policy config.
# 3: everything but the tensors is plain data (loaded with weights_only=True); format-2 files,
#    which pickled the PolicyConfig class, are not read (a cache retrains them).
CHECKPOINT_FORMAT = 3
NORMALISATION = ("measurement_mean", "measurement_std", "output_scale", "image_scale")


def plain(value: Any) -> Any:
    """Dataclasses, tuples and mappings as dicts and lists, recursively."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    return value


def policy_config_from_plain(data: Mapping[str, Any]) -> PolicyConfig:
    """The :class:`PolicyConfig` of :func:`plain` data (no observation spec; attach it separately)."""
    network = dict(_mapping(data["network"], "policy_config.network"))
    network["resnet_blocks"] = tuple(network["resnet_blocks"])
    correction = dict(_mapping(data["correction"], "policy_config.correction"))
    correction["alpha"] = dict(_mapping(correction["alpha"], "policy_config.correction.alpha"))
    inputs = data["measurement_inputs"]
    return PolicyConfig(method=data["method"], network=NetworkConfig(**network), loss=SoftLossConfig(**_mapping(data["loss"], "policy_config.loss")),
                        correction=CorrectionConfig(**correction),
                        measurement_inputs=None if inputs is None else tuple(int(i) for i in inputs),
                        parameter_features=data["parameter_features"])


def save_checkpoint(path: str | Path, policy: Policy, world: World, log: list[dict[str, float]],
                    extra: dict[str, Any] | None = None, observation: ObservationSpec | None = None) -> None:
    """Write the checkpoint atomically (temporary file, then rename). ``observation`` (or the one
    attached to the policy) is the raster and measurement the network was trained on: a planner
    loaded from the checkpoint renders and checks its observations with it."""
    if observation is not None:
        policy.attach_observation(observation)
    spec = policy.observation_spec
    if spec is None:
        raise ValueError("save_checkpoint: the policy has no observation spec; pass observation= "
                         "(World.observation_spec of the training images)")
    config = plain(dataclasses.replace(policy.config, observation=None))
    del config["observation"]
    payload = {
        "format": CHECKPOINT_FORMAT,
        "world": {"name": world.name, "structure": plain(world)},
        "policy_config": config,
        "observation": spec.to_dict(),
        "normalisation": {k: getattr(policy, k).detach().cpu().clone() for k in NORMALISATION},
        "state_dict": {k: v.detach().cpu().clone() for k, v in policy.state_dict().items()},
        "log": plain(log),
        "extra": plain(extra or {}),
    }
    payload["digest"] = content_digest(payload)
    buffer = io.BytesIO()
    torch.save(payload, buffer)
    write_atomic(Path(path), buffer.getvalue())


def load_checkpoint(path: str | Path, world: World | None = None) -> tuple[Policy, World, list[dict[str, float]]]:
    """Rebuild the policy (with its observation spec); with ``world`` given, a checkpoint of another
    structure is an error. Anything but a checkpoint of this format raises ``ValueError``."""
    try:
        payload = torch.load(Path(path), map_location="cpu", weights_only=True)
    except (OSError, RuntimeError, EOFError, ValueError, pickle.UnpicklingError, AttributeError, TypeError,
            IndexError, KeyError, UnicodeDecodeError, MemoryError) as error:
        raise ValueError(f"cannot read checkpoint {str(path)!r}: {_first_line(error)}") from None
    stored_format = payload.get("format") if isinstance(payload, dict) else None
    if type(stored_format) is not int or stored_format != CHECKPOINT_FORMAT:
        raise ValueError(f"{str(path)!r} is not a dcil-opt checkpoint (format {CHECKPOINT_FORMAT}); "
                         "retrain it with python -m studies.tools.train")
    try:
        if payload.get("digest") != content_digest(payload):
            raise ValueError("its content does not match its digest (changed after it was written)")
        stored = _mapping(payload["world"], "world")
        world_cls = WORLDS.get(stored["name"]) if isinstance(stored["name"], str) else None
        if world_cls is None:
            raise ValueError(f"unknown world {stored['name']!r}")
        checkpoint_world = _rebuild_world(world_cls, _mapping(stored["structure"], "world.structure"))
        config = policy_config_from_plain(_mapping(payload["policy_config"], "policy_config"))
        stored_normalisation = _mapping(payload["normalisation"], "normalisation")
        normalisation = {k: _tensor(stored_normalisation[k], f"normalisation.{k}") for k in NORMALISATION}
        state = {k: _tensor(v, f"state_dict.{k}") for k, v in _mapping(payload["state_dict"], "state_dict").items()}
        _check_layout(checkpoint_world, config, normalisation, state)
        policy = Policy(checkpoint_world, config, {k: v.numpy() for k, v in normalisation.items()})
        policy.load_state_dict(state)
        policy.attach_observation(ObservationSpec.from_dict(_mapping(payload["observation"], "observation")))
        log = [dict(_mapping(entry, "log entry")) for entry in payload["log"]]
    except (KeyError, TypeError, ValueError, RuntimeError, AttributeError, OverflowError, IndexError) as error:
        raise ValueError(f"checkpoint {str(path)!r} is damaged or from another version: "
                         f"{_first_line(error)}") from None
    if world is not None and world != checkpoint_world:
        raise ValueError(f"checkpoint {str(path)!r} was trained for {checkpoint_world}, not for {world}")
    policy.eval()
    return policy, checkpoint_world, log


def checkpoint_provenance(path: str | Path) -> tuple[dict[str, Any], list[dict[str, float]], str]:
    """A checkpoint's ``extra`` record (how it was trained, as its trainer stored it), its training
    log, and the digest of its weights alone (:func:`weights_digest`). Raises ``ValueError`` for
    anything but an intact checkpoint of this format."""
    load_checkpoint(path)  # the format, digest and layout checks
    payload = torch.load(Path(path), map_location="cpu", weights_only=True)
    return dict(payload["extra"]), [dict(entry) for entry in payload["log"]], weights_digest(payload)


def checkpoint_weights_digest(path: str | Path) -> str:
    """:func:`weights_digest` of the checkpoint at ``path`` (read, not checked: the caller has
    loaded it with :func:`load_checkpoint` before)."""
    return weights_digest(torch.load(Path(path), map_location="cpu", weights_only=True))


def weights_digest(payload: Mapping[str, Any]) -> str:
    """SHA-256 of what a trained model computes with: the normalisation and state-dict tensors
    (name, type, shape, bytes), without the log and the provenance, which hold wall times. Two
    trainings of one key that give this digest trained the same model."""
    digest = hashlib.sha256()
    for part in ("normalisation", "state_dict"):
        for name, tensor in sorted(payload[part].items()):
            digest.update(f"{part}.{name} {tensor.dtype} {tuple(tensor.shape)}".encode())
            digest.update(tensor.detach().cpu().contiguous().numpy().tobytes() if tensor.numel() else b"")
    return digest.hexdigest()


def content_digest(payload: Mapping[str, Any]) -> str:
    """SHA-256 of a checkpoint payload without its ``digest``: the plain parts as sorted JSON, then
    every tensor's name, type, shape and bytes."""
    digest = hashlib.sha256()
    tensors: list[tuple[str, torch.Tensor]] = []

    def plain_part(value: Any, name: str) -> Any:
        if isinstance(value, torch.Tensor):
            tensors.append((name, value))
            return f"<tensor {name}>"
        if isinstance(value, dict):
            return {str(k): plain_part(v, f"{name}.{k}") for k, v in value.items()}
        if isinstance(value, (list, tuple)):
            return [plain_part(v, f"{name}[{i}]") for i, v in enumerate(value)]
        return value

    parts = plain_part({k: v for k, v in payload.items() if k != "digest"}, "")
    digest.update(json.dumps(parts, sort_keys=True, default=repr).encode())
    for name, tensor in sorted(tensors, key=lambda item: item[0]):
        digest.update(f"{name} {tensor.dtype} {tuple(tensor.shape)}".encode())
        digest.update(tensor.detach().cpu().contiguous().numpy().tobytes() if tensor.numel() else b"")
    return digest.hexdigest()


def _first_line(error: BaseException) -> str:
    """The first line of an error's message (its type when it has none), at most 200 characters."""
    lines = str(error).splitlines()
    return (lines[0] if lines else type(error).__name__)[:200]


def _mapping(value: Any, name: str) -> dict:
    if not isinstance(value, dict):
        raise ValueError(f"{name} is a {type(value).__name__}, not a dictionary")
    return value


def _tensor(value: Any, name: str) -> torch.Tensor:
    if not isinstance(value, torch.Tensor):
        raise ValueError(f"{name} is a {type(value).__name__}, not a tensor")
    return value


def _check_layout(world: World, config: PolicyConfig, normalisation: Mapping[str, torch.Tensor],
                  state: Mapping[str, torch.Tensor]) -> None:
    """The stored tensors have the names and shapes the configured policy has, checked on torch's
    ``meta`` device (nothing allocated), before the real policy is built."""
    with torch.device("meta"):
        expected = Policy(world, config, {k: torch.empty(v.shape) for k, v in normalisation.items()}).state_dict()
    missing, unexpected = sorted(set(expected) - set(state)), sorted(set(state) - set(expected))
    if missing or unexpected:
        raise ValueError(f"state_dict: missing {missing[:3]}, unexpected {unexpected[:3]}")
    for name, tensor in expected.items():
        if tuple(state[name].shape) != tuple(tensor.shape):
            raise ValueError(f"state_dict.{name}: shape {tuple(state[name].shape)}, the configuration "
                             f"makes {tuple(tensor.shape)}")


def _rebuild_world(world_cls: type, structure: Mapping[str, Any]) -> World:
    fields = {f.name: f for f in dataclasses.fields(world_cls)}
    unknown = sorted(set(structure) - set(fields))
    if unknown:  # a renamed field must not fall back to its default unnoticed
        raise ValueError(f"{world_cls.__name__} has no fields {unknown}")
    values = {}
    defaults = world_cls()
    for name, value in structure.items():
        default = getattr(defaults, name)
        if dataclasses.is_dataclass(default):
            values[name] = type(default)(**value)
        elif isinstance(default, tuple):
            values[name] = tuple(value)
        else:
            values[name] = value
    world = world_cls(**values)
    limits = LIMITS[world.name]  # a tampered structure must not build a giant NLP
    sizes = {"horizon": (world.horizon, limits.horizon), "n_obstacles": (world.n_obstacles, limits.obstacles)}
    if limits.boundary_points is not None:
        sizes["n_segments"] = (world.n_segments, limits.boundary_points - 1)
    for name, (size, limit) in sizes.items():
        if size > limit:
            raise ValueError(f"world.structure.{name} = {size}; at most {limit} (docs/design.md §9)")
    return world
