"""The model zoo: trained checkpoints committed to the repository, with a manifest.

``models/manifest.json`` has one entry per model, named by its cache key (``studies.framework.models.model_key``):
which slot it fills (world, method, profile, seed, loss norm), how it was trained (data-set key,
training configuration, commit, wall and CPU time, samples, best validation epoch and loss) and the
SHA-256 of its file. A study finds a model here by key when its cache lacks it; a file whose hash
is not the manifest's is refused (:class:`ZooIntegrityError`) and never loaded.

Writes (``publish``) hold the zoo's lock and replace the file and then the manifest atomically, so
two builders can add models side by side and a reader never sees a half-written one.
"""

from __future__ import annotations

import json
import os
import shutil
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, Iterator, Mapping

from dcil_opt.atomic import atomic_path, file_lock, file_sha256, write_atomic

MANIFEST_FORMAT = 1
# The repository's own zoo (a source checkout); $DCIL_OPT_ZOO or --zoo points elsewhere.
DEFAULT_ZOO = Path(os.environ.get("DCIL_OPT_ZOO", Path(__file__).resolve().parents[2] / "models"))


class ZooIntegrityError(ValueError):
    """A zoo file that is missing or whose content is not what its manifest entry says."""


@dataclass(frozen=True)
class ZooSlot:
    """What a zoo model is for: one learned method of one world, profile, training seed and loss
    norm (the loss ablation's ``squared`` models beside the default ``unsquared`` ones)."""

    world: str
    method: str
    profile: str
    seed: int
    norm: str = "unsquared"

    @property
    def name(self) -> str:
        """``world/method/profile/seedN`` (with ``/squared`` for the loss ablation's models)."""
        tail = "" if self.norm == "unsquared" else f"/{self.norm}"
        return f"{self.world}/{self.method}/{self.profile}/seed{self.seed}{tail}"

    def file_name(self, key: str) -> str:
        """The file's path inside the zoo: one folder per world and profile, the key in the name."""
        norm = "" if self.norm == "unsquared" else f"-{self.norm}"
        return f"{self.world}/{self.profile}/{self.method}{norm}-seed{self.seed}-{key}.pt"


@dataclass(frozen=True)
class ZooEntry:
    """One manifest entry: the model of ``key`` in ``slot``, and how it was trained."""

    key: str
    slot: ZooSlot
    file: str  # relative to the zoo folder
    sha256: str
    bytes: int
    method_revision: int  # the method's training revision when it was trained (dcil_opt.methods)
    dataset_key: str
    training: dict[str, Any]  # TrainingConfig.as_record() without the progress flag
    stages: tuple[str, ...]  # the keys of its chain: the first stage's, then each DAgger round's
    commit: str  # the commit whose code trained the final stage
    training_wall_s: float  # the final stage's training (one core); the chain's is chain_wall_s
    training_cpu_s: float
    # The chain on one core once its expert data set exists (the build rolls those out first, shared):
    # every stage's training and DAgger roll-outs included; None: not timed.
    chain_wall_s: float | None
    train_samples: int
    validation_samples: int
    epochs_run: int
    best_epoch: int
    best_val_loss: float
    weights_sha256: str  # of the tensors alone (dcil_opt.checkpoints.weights_digest)
    # What bit-identical weights depend on beyond the key (torch build, CPU capability, machine;
    # studies.zoo.canaries.platform_record) where the whole chain was trained on one; None: not recorded.
    platform: dict[str, str] | None = None

    def as_record(self) -> dict[str, Any]:
        record = asdict(self)
        record["stages"] = list(self.stages)
        return record

    @classmethod
    def from_record(cls, record: Mapping[str, Any]) -> ZooEntry:
        """The entry a manifest record describes; a record of other fields, or one whose file is not
        where its slot and key put it (inside the zoo), raises :class:`ZooIntegrityError`."""
        try:
            fields = dict(record)
            fields["slot"] = ZooSlot(**fields["slot"])
            fields["stages"] = tuple(fields["stages"])
            entry = cls(**fields)
        except (TypeError, KeyError, ValueError) as error:
            raise ZooIntegrityError(f"zoo manifest: a malformed entry ({error})") from None
        # The file name follows from slot and key, so a manifest can never name a path outside
        # the zoo (a file that publish() would replace or a lookup would read).
        if entry.file != entry.slot.file_name(entry.key):
            raise ZooIntegrityError(f"zoo manifest: {entry.key} names the file {entry.file!r}, not "
                                    f"{entry.slot.file_name(entry.key)!r}")
        return entry


class Zoo:
    """The zoo at ``folder``: its manifest, verified lookups and atomic publishing."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)

    @property
    def manifest_path(self) -> Path:
        """``models/manifest.json``: one entry per model, by key."""
        return self.folder / "manifest.json"

    def entries(self) -> dict[str, ZooEntry]:
        """Every manifest entry by key (none when the zoo has no manifest)."""
        try:
            document = json.loads(self.manifest_path.read_text())
        except FileNotFoundError:
            return {}
        except (OSError, ValueError) as error:
            raise ZooIntegrityError(f"zoo manifest {str(self.manifest_path)!r} cannot be read: {error}") from None
        if not isinstance(document, dict) or document.get("format") != MANIFEST_FORMAT \
                or not isinstance(document.get("models"), dict):
            raise ZooIntegrityError(f"zoo manifest {str(self.manifest_path)!r} is not of format {MANIFEST_FORMAT}")
        return {key: ZooEntry.from_record(record) for key, record in document["models"].items()}

    def entry(self, key: str) -> ZooEntry | None:
        """The manifest entry of ``key``, or None."""
        return self.entries().get(key)

    def verified_path(self, entry: ZooEntry) -> Path:
        """The path of ``entry``'s file once its SHA-256 is the manifest's; raises
        :class:`ZooIntegrityError` otherwise, before anything loads it."""
        path = self.folder / entry.file
        if not path.is_file():
            raise ZooIntegrityError(f"zoo: {entry.slot.name} ({entry.key}) is in the manifest but {str(path)!r} "
                                    "is missing")
        actual = file_sha256(path)
        if actual != entry.sha256:
            raise ZooIntegrityError(f"zoo: {str(path)!r} has SHA-256 {actual[:12]}..., its manifest entry says "
                                    f"{entry.sha256[:12]}...; refusing to load it (restore the file, or rebuild it "
                                    "with python -m studies.zoo build, or run with --retrain)")
        return path

    def publish(self, source: str | Path, entry: ZooEntry, replace_older: bool = True) -> Path:
        """Copy the checkpoint ``source`` in as ``entry`` (whose ``sha256`` must be the file's)
        and record it. With ``replace_older`` the slot's earlier entries of other keys go, except
        the stages of ``entry``'s chain (the first model of a chain that a DAgger stage lengthens
        stays: a rebuild of the chain starts from it); without, every other entry stays (a chain
        trained beside the ones the studies use, ``build --dagger-episodes``). Both files are
        replaced atomically under the zoo's lock."""
        if file_sha256(source) != entry.sha256:
            raise ZooIntegrityError(f"zoo: {str(source)!r} changed before it was published")
        with self.lock():
            target = self.folder / entry.file
            with atomic_path(target) as temporary:
                shutil.copyfile(source, temporary)
            entries = self.entries()
            replaced = [e for e in entries.values() if replace_older and e.slot == entry.slot
                        and e.key != entry.key and e.key not in entry.stages]
            for old in replaced:  # a stale model of the same slot: its file goes with its entry
                del entries[old.key]
            entries[entry.key] = entry
            self._write(entries)  # first the manifest: a crash here leaves no entry without its file
            for old in replaced:
                (self.folder / old.file).unlink(missing_ok=True)
        return target

    def lock(self):
        """The zoo's write lock (a file beside the manifest, ignored by git)."""
        return file_lock(self.folder / ".lock")

    def _write(self, entries: Mapping[str, ZooEntry]) -> None:
        ordered = sorted(entries.values(), key=lambda e: (e.slot.world, e.slot.profile, e.slot.method,
                                                          e.slot.norm, e.slot.seed, len(e.stages)))
        document = {"format": MANIFEST_FORMAT, "models": {e.key: e.as_record() for e in ordered}}
        write_atomic(self.manifest_path, json.dumps(document, indent=1) + "\n")

    def __iter__(self) -> Iterator[ZooEntry]:
        return iter(self.entries().values())
