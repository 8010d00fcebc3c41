"""The Python API: solve one instance, train one model, simulate one scenario, run a study.

Each function is what the matching command line does (``python -m solvers``, ``python -m
studies.tools.train``, one closed-loop episode, ``python -m studies.NAME``), for notebooks and scripts::

    from studies.api import solve, train_model, scenario, simulate, run_study

Bad input raises ``ValueError`` (an :class:`~dcil_opt.InstanceError` for instance fields) naming
the field. The design notes (``docs/design.md``) describe the instance and plan formats and the
profiles.
"""

from __future__ import annotations

import importlib
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from dcil_opt import Plan, ProblemInstance, load_instance, parse_instance
from dcil_opt.methods import TRAINED_METHODS
from sims.environment import EpisodeRecord
from sims.render import write_animation
from sims.simulator import SimulatorConfig, run_episode
from solvers import MODEL_METHODS, make_planner

from .framework.episodes import MODEL_OF, EpisodeTask, Scenario, controller, environment, measure
from .framework.models import DEFAULT_CACHE
from .framework.profiles import PROFILES, training_setup
from .framework.runner import EXIT_USAGE
from .tools.train import trained_stages
from .worlds import study_world

STUDIES = ("infeasible_start", "loss_ablation", "closed_loop", "runtime")
TRAINABLE = TRAINED_METHODS  # dkm-corr and qp plan with the dkm model, the hybrids with dcil's


def solve(instance: ProblemInstance | Mapping[str, Any] | str | Path, method: str,
          model: str | Path | None = None, warm_start: Plan | None = None, **options: Any) -> Plan:
    """Plan one step with any method. ``instance``: a :class:`ProblemInstance`, a decoded instance
    JSON object or the path of an instance file; ``model``: the checkpoint of a learned method (and
    of the hybrids; optional for ``qp``); ``options``: the backend's own (e.g. ``options=IpoptOptions(...)``)."""
    if isinstance(instance, (str, Path)):
        instance = load_instance(instance)
    elif not isinstance(instance, ProblemInstance):
        instance = parse_instance(instance)
    if method in MODEL_METHODS and model is None:
        raise ValueError(f"model: method {method!r} needs a checkpoint (train_model(...) returns one)")
    if model is not None:
        options["model"] = model
    return make_planner(method, **options).plan(instance, warm_start)


def train_model(world: str, method: str, profile: str = "default", seed: int = 0,
                cache: str | Path = DEFAULT_CACHE, device: str = "cpu", progress: bool = False) -> Path:
    """Train (or find in the cache or the model zoo) one model of ``method`` for ``world`` at
    ``profile``'s sizes and return its checkpoint's path (the data set is built first when it is not cached; where the
    profile has a DAgger stage, the path is that stage's model)."""
    if method not in TRAINABLE:
        raise ValueError(f"method: expected one of {TRAINABLE}, got {method!r}")
    if profile not in PROFILES:
        raise ValueError(f"profile: expected one of {PROFILES}, got {profile!r}")
    setup = training_setup(world, method, profile, seed, device)
    return trained_stages(setup, cache, progress)[-1].path


@dataclass(frozen=True)
class Simulation:
    """One closed-loop episode: its full record and the metrics the studies report for it."""

    record: EpisodeRecord
    metrics: dict[str, Any]
    animation: Path | None = None


def scenario(world: str, seed: int, time_limit_s: float | None = None, **start: Any) -> Scenario:
    """A closed-loop scenario of ``world``: its episode (or route) ``seed`` and the world's own start
    fields ``start`` (e.g. driving's ``route_length_m``, the robot's ``margin_depth_m``; the others
    at their defaults)."""
    return study_world(world).scenario(seed, time_limit_s, **start)


def simulate(scenario: Scenario, method: str, models: Mapping[str, str | Path] | None = None,
             animation: str | Path | None = None) -> Simulation:
    """Run ``method`` (a backend name or ``"expert"``) closed loop on ``scenario``. ``models`` maps
    a trained method to its checkpoint (``{"dcil": path}``; the hybrids use ``"dcil"``, ``dkm-corr``
    and ``qp`` use ``"dkm"``); ``animation``: also write the episode there (.gif, or .mp4 with ffmpeg)."""
    chosen = {name: str(path) for name, path in (models or {}).items()}
    task = EpisodeTask(scenario, method, chosen)
    trained = MODEL_OF.get(method)
    if trained is not None and trained not in chosen:
        raise ValueError(f"models: method {method!r} needs a {trained!r} checkpoint")
    env = environment(scenario)
    max_steps = None if scenario.time_limit_s is None else int(round(scenario.time_limit_s / env.sim_dt))
    record = run_episode(env, controller(task), SimulatorConfig(max_steps=max_steps))
    written = None if animation is None else write_animation(env, record, animation)
    metrics = measure(task, env, record, wall_s=float("nan")).row
    return Simulation(record, {k: v for k, v in metrics.items() if k != "timing"}, written)


def run_study(name: str, profile: str = "default", out: str | Path | None = None, **flags: Any) -> dict[str, Any]:
    """Run a study as ``python -m studies.NAME`` does and return its results document
    (``results.json``). ``flags`` are the CLI's flags by name: ``seeds=2, executor="serial",
    cache="...", quiet=True, animate=3``; a flag set to True is passed bare."""
    if name not in STUDIES:
        raise ValueError(f"name: expected one of {STUDIES}, got {name!r}")
    argv = ["--profile", profile]
    folder = Path(out) if out is not None else Path("results") / f"{name}-{profile}"
    argv += ["--out", str(folder)]
    for flag, value in flags.items():
        option = "--" + flag.replace("_", "-")
        if value is True:
            argv.append(option)
        elif value is not False and value is not None:
            argv += [option, str(value)]
    code = importlib.import_module(f"studies.{name}").main(argv)
    if code == EXIT_USAGE:
        raise ValueError(f"run_study({name!r}): bad flags {flags} (the message is on stderr)")
    return json.loads((folder / "results.json").read_text())


__all__ = ["solve", "train_model", "scenario", "simulate", "Simulation", "run_study", "Scenario", "STUDIES", "TRAINABLE"]
