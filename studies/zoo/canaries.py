"""Canaries against stale zoo models: a smoke-size twin of every learned method of every world.

A model's key names what trains it (data-set spec, training configuration, the method's training
revision), so a change to the training code that leaves the key alone makes every zoo model of that
key one the current code would not train. Each canary is the smoke profile's model of a world and
method, trained in seconds: ``models/canaries.json`` keeps its key and the SHA-256 of its weights
(``dcil_opt.checkpoints.weights_digest``), and ``tests/studies/test_zoo_canaries.py`` trains them
again. The same key with other weights fails the test and names the method; the fix is a revision
bump of the method (``dcil_opt.methods``: its keys change, its zoo models turn stale) or a rebuild.

Weights are bit-identical on one platform (torch build and CPU capability); on another, the kernels
sum in another order, and a few epochs carry that apart by more than rounding (AVX2 against AVX-512:
beyond 1e-3 in the L1 norms of 9 of robot IL's tensors). So the file keeps one record per platform it
was written on, compared digest by digest; on a platform it has no record of, the test compares
each tensor's L1 norm with the first record's to a relative 1e-3.
"""

from __future__ import annotations

import json
import platform
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Mapping

import torch

from dcil_opt.atomic import write_atomic
from dcil_opt.checkpoints import weights_digest

from ..framework.models import trained_model
from ..framework.profiles import training_setup

CANARY_PROFILE = "smoke"
CANARY_SEED = 0
FINGERPRINT_RTOL = 1e-3


@dataclass(frozen=True)
class Canary:
    """A smoke model's key and what it trained."""

    world: str
    method: str
    key: str
    weights_sha256: str
    fingerprint: dict[str, float]  # each tensor's L1 norm (float64)

    def differences(self, other: Canary, same_platform: bool) -> str | None:
        """Why ``other`` (trained now) is not this canary; None when it is."""
        if other.key != self.key:
            return (f"{self.world}/{self.method}: its smoke key is now {other.key}, the canary's is {self.key}: "
                    "the training setup changed; record the new canaries with python -m studies.zoo canaries --write "
                    "(the zoo's models of the changed key are stale: python -m studies.zoo status)")
        if same_platform:
            if other.weights_sha256 == self.weights_sha256:
                return None
            return (f"{self.world}/{self.method}: the same key {self.key} now trains other weights "
                    f"({other.weights_sha256[:12]} instead of {self.weights_sha256[:12]}): a training change without a "
                    f"revision bump; raise METHODS[{self.method!r}].training_revision (dcil_opt/methods.py)")
        off = [name for name, value in self.fingerprint.items()
               if abs(other.fingerprint.get(name, float("nan")) - value) > FINGERPRINT_RTOL * max(abs(value), 1e-12)]
        if not off:
            return None
        return (f"{self.world}/{self.method}: the same key {self.key} now trains other weights ({len(off)} tensors' "
                f"L1 norms differ by more than {FINGERPRINT_RTOL:g}, e.g. {off[0]}): a training change without a "
                f"revision bump; raise METHODS[{self.method!r}].training_revision (dcil_opt/methods.py)")


def platform_record() -> dict[str, str]:
    """What bit-identical training depends on beyond the code: the torch build and the CPU kernels."""
    return {"torch": torch.__version__, "cpu_capability": torch.backends.cpu.get_cpu_capability(),
            "machine": platform.machine()}


def train_canary(world: str, method: str, cache: str | Path) -> Canary:
    """Train ``method``'s smoke model of ``world`` into ``cache`` (the zoo is not looked in) and
    describe it."""
    model = trained_model(training_setup(world, method, CANARY_PROFILE, CANARY_SEED), Path(cache), zoo=None)
    payload = torch.load(model.path, map_location="cpu", weights_only=True)
    fingerprint = {f"{part}.{name}": float(tensor.double().abs().sum())
                   for part in ("normalisation", "state_dict") for name, tensor in sorted(payload[part].items())}
    return Canary(world, method, model.key, weights_digest(payload), fingerprint)


def canaries_path(zoo: str | Path) -> Path:
    return Path(zoo) / "canaries.json"


def read_canaries(zoo: str | Path) -> tuple[dict[str, str], dict[str, Canary]]:
    """The platform and canaries (by ``world/method``) of this platform's record, else of the first."""
    records = _records(canaries_path(zoo))
    here = platform_record()
    record = next((r for r in records if r["platform"] == here), records[0])
    return record["platform"], {name: Canary(**canary) for name, canary in record["canaries"].items()}


def write_canaries(zoo: str | Path, canaries: Mapping[str, Canary]) -> Path:
    """Record ``canaries`` as this platform's, keeping the other platforms' records."""
    path = canaries_path(zoo)
    here = platform_record()
    record = {"platform": here, "canaries": {name: asdict(canary) for name, canary in sorted(canaries.items())}}
    records = _records(path) if path.exists() else []
    # In place when this platform has one (the first record is what unknown platforms compare with).
    mine = [i for i, r in enumerate(records) if r["platform"] == here]
    if mine:
        records[mine[0]] = record
    else:
        records.append(record)
    document: dict[str, Any] = {"platforms": records}
    return write_atomic(path, json.dumps(document, indent=1) + "\n")


def _records(path: Path) -> list[dict[str, Any]]:
    document = json.loads(path.read_text())
    return document["platforms"] if "platforms" in document else [document]  # one record, as first written
