"""Which models the zoo should hold, and the state of each: present, missing, stale or damaged."""

from __future__ import annotations

import statistics
from dataclasses import dataclass, replace
from enum import Enum
from pathlib import Path
from typing import Iterable, Sequence

from dcil_opt.methods import TRAINED_METHODS

from ..framework.models import chain_stages
from ..framework.profiles import DaggerStage, TrainingSetup, training_setup, with_norm
from ..worlds import STUDY_WORLDS
from .store import Zoo, ZooEntry, ZooIntegrityError, ZooSlot

DEFAULT_STUDY_WORLDS = tuple(name for name, suite in STUDY_WORLDS.items() if suite.default_study)
ZOO_SEEDS = (0, 1, 2)  # the README's tables: three training seeds
LOSS_ABLATION_METHODS = ("sl", "dcil")  # trained on the squared loss too (studies.loss_ablation)


class SlotState(str, Enum):
    PRESENT = "present"  # the current key's model, its file as the manifest says
    MISSING = "missing"  # no model of the slot
    STALE = "stale"  # a model of another key: the code now trains another one (a revision bump, a new setting)
    DAMAGED = "damaged"  # the current key's entry, but its file is missing or has another hash


@dataclass(frozen=True)
class SlotStatus:
    slot: ZooSlot
    key: str  # what the current code trains for the slot
    state: SlotState
    stages: int  # of the chain the current code trains for the slot
    entry: ZooEntry | None  # the current key's entry (present, damaged) or the slot's older one (stale)
    detail: str = ""


def slot_setup(slot: ZooSlot, device: str = "cpu", dagger: DaggerStage | None = None) -> TrainingSetup:
    """The training setup of ``slot`` at the current code (its whole chain). ``dagger``: this DAgger
    stage in place of the profile's (None: the profile's), to train a change of the profile into the
    zoo in pieces, beside the models the studies use, before the profile takes it."""
    setup = with_norm(training_setup(slot.world, slot.method, slot.profile, slot.seed, device), slot.norm)
    return setup if dagger is None else replace(setup, dagger=dagger)


def slot_key(slot: ZooSlot, dagger: DaggerStage | None = None) -> str:
    """The key of the slot's model: its chain's last stage's (``dagger`` as in :func:`slot_setup`)."""
    return chain_stages(slot_setup(slot, dagger=dagger))[-1][1]


def study_slots(profile: str = "default", seeds: Sequence[int] = ZOO_SEEDS,
                worlds: Sequence[str] = DEFAULT_STUDY_WORLDS, methods: Sequence[str] = TRAINED_METHODS,
                norms: Sequence[str] = ("unsquared",)) -> list[ZooSlot]:
    """The slots of the default studies, seed-major (the first seed's models first: they are what
    the default one-seed studies need): every learned method of each world, and with ``squared``
    the loss ablation's methods on the squared loss."""
    return [ZooSlot(world, method, profile, seed, norm) for seed in seeds for norm in norms for world in worlds
            for method in methods if norm == "unsquared" or method in LOSS_ABLATION_METHODS]


def slot_status(zoo: Zoo, slots: Iterable[ZooSlot], dagger: DaggerStage | None = None) -> list[SlotStatus]:
    """The state of each slot in ``zoo`` (every present file's hash is checked; ``dagger`` as in
    :func:`slot_setup`)."""
    entries = zoo.entries()
    result = []
    for slot in slots:
        chain = [key for _, key in chain_stages(slot_setup(slot, dagger=dagger))]
        key, stages = chain[-1], len(chain)
        entry = entries.get(key)
        if entry is not None:
            try:
                zoo.verified_path(entry)
                result.append(SlotStatus(slot, key, SlotState.PRESENT, stages, entry))
            except ZooIntegrityError as error:
                result.append(SlotStatus(slot, key, SlotState.DAMAGED, stages, entry, str(error)))
            continue
        # A model of the slot that is an earlier stage of its chain is not stale: the chain goes on from it.
        older = [e for e in entries.values() if e.slot == slot and e.key not in chain]
        if older:
            result.append(SlotStatus(slot, key, SlotState.STALE, stages, older[0],
                                     f"holds {older[0].key} (trained at {older[0].commit[:10]})"))
        else:
            result.append(SlotStatus(slot, key, SlotState.MISSING, stages, None))
    return result


def estimated_minutes(zoo: Zoo, slot: ZooSlot, stages: int = 1) -> float | None:
    """The measured time of a chain of ``stages`` stages of the slot's world, method and norm at its
    profile (the median over the zoo's models of other seeds; the loss norm does not change a
    step's cost, so the other norm's when this one has none), in minutes; None before any was
    measured."""
    def times(same_norm: bool) -> list[float]:
        return [e.chain_wall_s for e in zoo if e.chain_wall_s is not None and e.slot.world == slot.world
                and e.slot.method == slot.method and e.slot.profile == slot.profile
                and len(e.stages) == stages and (e.slot.norm == slot.norm) == same_norm]
    measured = times(True) or times(False)
    return statistics.median(measured) / 60 if measured else None


def status_lines(zoo_folder: str | Path, statuses: Sequence[SlotStatus]) -> list[str]:
    """``python -m studies.zoo status``'s table and its totals."""
    zoo = Zoo(zoo_folder)
    lines = [f"{'model':<34} {'state':<8} {'key':<20} {'trained at':<10} {'chain [min]':>11}  note"]
    for status in statuses:
        entry = status.entry
        commit = entry.commit[:10] if entry is not None else ""
        chain = f"{entry.chain_wall_s / 60:.1f}" if entry is not None and entry.chain_wall_s is not None else ""
        note = status.detail
        if status.state is not SlotState.PRESENT and not note:
            estimate = estimated_minutes(zoo, status.slot, status.stages)
            note = "estimate: " + (f"{estimate:.0f} min on one core" if estimate is not None else "none measured yet")
        lines.append(f"{status.slot.name:<34} {status.state.value:<8} {status.key:<20} {commit:<10} {chain:>11}  {note}")
    counts = {state: sum(s.state is state for s in statuses) for state in SlotState}
    lines.append(", ".join(f"{n} {state.value}" for state, n in counts.items()) + f" of {len(statuses)}")
    left = [s for s in statuses if s.state is not SlotState.PRESENT]
    if left:
        estimates = [estimated_minutes(zoo, s.slot, s.stages) for s in left]
        known = [e for e in estimates if e is not None]
        unknown = len(estimates) - len(known)
        lines.append(f"left: {len(left)} model(s), about {sum(known) / 60:.1f} core-hours by the chains measured so far"
                     + (f" (+{unknown} with no measurement yet)" if unknown else ""))
    return lines
