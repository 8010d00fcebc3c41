"""Train one learned configuration and judge it in the closed loop: the experiment behind the
profiles' data and training sizes. ``python -m studies.tools.diagnose --world driving --episodes 120``.

It changes one thing against a world's ``default`` profile (data size, sampling, labels, the
measurement the network sees, epochs; ``--profile smoke`` puts the same changes on the smoke
sizes, a plumbing check in seconds) and prints, per method, the success rate with its Wilson
95 % interval, the mean driving score or time, how the failed episodes ended (``sims.diagnosis``),
and what the training did (samples, best validation epoch, minutes). The scenarios are the
closed-loop study's kind: unseen robot episodes, or routes of the test towns, each with the world's
own time limit unless ``--time-limit`` caps it. One training seed: its intervals cover the
episodes, not the training noise.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from pathlib import Path
from typing import Any, Sequence

from dcil_opt.methods import TRAINED_METHODS
from dcil_opt.validation import file_path, one_line
from sims.perturbation import ControlPerturbation, LabelSource
from sims.town import TOWN_FAMILIES

from ..framework.episodes import learner_factory
from ..framework.executors import Executor
from ..framework.judging import judge, judge_again, write_document
from ..framework.models import DEFAULT_CACHE, TrainedModel, TrainingJob, prepare_training_data, train_job
from ..framework.profiles import DaggerStage, TrainingSetup, dagger_stage_name, training_setup
from ..framework.runner import EXIT_USAGE, OneLineParser, UsageError
from ..worlds import STUDY_WORLDS

METHODS = TRAINED_METHODS
# What --judge takes from the command line; the rest of a judged model's setup is its document's.
JUDGE_FLAGS = ("world", "judge", "scenarios", "eval_route_length", "time_limit", "workers", "cache", "out")


def _indices(text: str) -> tuple[int, ...] | None | str:
    """``all`` (None: every entry), ``profile`` (left as the profile has it) or ``I,J,...``."""
    return None if text == "all" else text if text == "profile" else tuple(int(i) for i in text.split(","))


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="python -m studies.tools.diagnose", description=__doc__.split("\n\n")[0])
    parser.add_argument("--world", choices=tuple(STUDY_WORLDS), required=True)
    parser.add_argument("--methods", nargs="+", choices=METHODS, default=["sl", "dcil"])
    parser.add_argument("--profile", choices=("smoke", "default"), default="default",
                        help="the sizes the other flags change (default: default; smoke: a plumbing check)")
    parser.add_argument("--seed", type=int, default=0, help="training seed (default 0)")
    parser.add_argument("--episodes", type=int, help="expert episodes / routes of the data set (default: the profile's)")
    parser.add_argument("--sample-every", type=int, help="simulator steps between samples (default: the profile's)")
    parser.add_argument("--route-length", type=float, help="driving data: route length in m (default: the profile's)")
    parser.add_argument("--town-family", choices=tuple(f for f in TOWN_FAMILIES if f != "test"),
                        help="driving data: the training towns' family (default: the profile's)")
    parser.add_argument("--towns", type=int, help="driving data: training towns the routes are spread over "
                        "(default: the profile's)")
    parser.add_argument("--label-tail", choices=("on", "off"), help="label the last H*dt of each episode "
                        "with the clean expert continued past its end (default: the profile's)")
    parser.add_argument("--driver-noise", type=float, nargs=2, metavar=("ACCEL", "STEER"),
                        help="driving data: the driver's own OU noise, m/s^2 and rad (default: the profile's)")
    parser.add_argument("--start-spread", type=float, nargs=2, metavar=("LATERAL", "HEADING"),
                        help="driving data: spawn each route's car within ±LATERAL m and ±HEADING rad of its "
                             "lane centre (default: the profile's)")
    parser.add_argument("--dart", type=float, nargs="+", metavar="STD",
                        help="DART perturbation of the executed control, one std per control (clean-expert labels)")
    parser.add_argument("--measurement-inputs", type=_indices, default="profile", metavar="I,J,...|all",
                        help="measurement entries the network sees (default: the profile's)")
    parser.add_argument("--parameter-features", choices=("on", "off"), default=None,
                        help="the network also sees the world's features of p (driving: the lane centre ahead and "
                             "the stop-line distance in the ego frame; default: the profile's)")
    parser.add_argument("--dagger", type=int, metavar="EPISODES",
                        help="DAgger: each trained model drives EPISODES more data episodes per round, the clean "
                             "expert labels every state reached, and the method is trained again on all of them; "
                             "every stage's models are judged (0: none; default: the profile's)")
    parser.add_argument("--dagger-rounds", type=int, default=None, metavar="N",
                        help="DAgger iterations: round k's model drives round k+1's episodes, and each round trains "
                             "on the expert's episodes and every round's so far; every round's models are judged "
                             "(METHOD/dagger, METHOD/dagger2, ...; default: the profile's)")
    parser.add_argument("--dagger-driver", choices=METHODS, default=None, metavar="METHOD",
                        help="the DAgger stage's episodes are driven by this method's model of the stage before, "
                             "for every method (one of --methods; default: each method drives its own)")
    parser.add_argument("--dagger-expert-share", type=float, default=None, metavar="BETA",
                        help="the DAgger stage's probability that a step executes the expert's control (default 0)")
    parser.add_argument("--dagger-drop-repeats", choices=("on", "off"), default=None,
                        help="the DAgger stage keeps a stuck learner's repeated sample (same p and measurement as "
                             "the previous one) once (default: the profile's)")
    parser.add_argument("--control-weights", type=lambda text: tuple(float(w) for w in text.split(",")),
                        default=None, metavar="W1,W2",
                        help="weights of each control's squared error in the loss' lambda_u term (default: the world's; "
                             "driving 1,250)")
    parser.add_argument("--epochs", type=int, help="training epochs (default: the profile's)")
    parser.add_argument("--scenarios", type=int, default=12, help="closed-loop episodes / routes (default 12)")
    parser.add_argument("--eval-route-length", type=float, default=200.0, help="driving: test route length in m")
    parser.add_argument("--time-limit", type=float, default=None, help="cap per episode in s (default: the world's)")
    parser.add_argument("--workers", type=int, default=None, help="worker processes (default: the CPU cores)")
    parser.add_argument("--cache", default=str(DEFAULT_CACHE))
    parser.add_argument("--out", default=None, help="also write the rows and summary as JSON here")
    parser.add_argument("--judge", type=file_path, default=None, metavar="DOC.json",
                        help="judge again the models an earlier --out document names (its labels and model keys), "
                             "from the cache, under the current code: nothing is built or trained, so only the "
                             "scenario, cache, worker and output flags apply")
    return parser


# Flags that change the world's own episode configuration (DatasetSpec.episode_config): flag, field.
EPISODE_FLAGS = (("route_length", "route_length_m"), ("towns", "n_towns"), ("town_family", "town_family"),
                 ("start_spread", "start_spread"), ("driver_noise", "driver"))


def setup_of(args: argparse.Namespace, method: str) -> TrainingSetup:
    """The ``--profile`` setup of ``method`` (``default`` unless asked) with the flags' changes."""
    base = training_setup(args.world, method, args.profile, args.seed)
    data: dict[str, Any] = {}
    for flag, field in (("episodes", "n_episodes"), ("sample_every", "sample_every")):
        if getattr(args, flag) is not None:
            data[field] = getattr(args, flag)
    if args.label_tail is not None:
        data["label_tail"] = args.label_tail == "on"
    config = base.dataset.episode_config  # how the world draws its data episodes
    changes = {field: (flag, getattr(args, flag)) for flag, field in EPISODE_FLAGS if getattr(args, flag) is not None}
    for field, (flag, _) in changes.items():
        if field not in {f.name for f in dataclasses.fields(config)}:
            raise UsageError(f"--{flag.replace('_', '-')}: the {args.world} world's data sets have no {field}")
    values = {field: value for field, (_, value) in changes.items()}
    if "driver" in values:  # --driver-noise: the driver's own noise; the rest of the driver as the profile's
        acceleration, steering = values["driver"]
        values["driver"] = dataclasses.replace(config.driver, acceleration_noise=acceleration, steering_noise=steering)
    if values:
        data["episode_config"] = dataclasses.replace(config, **values)
    if args.dart is not None:
        data["perturbation"] = ControlPerturbation(tuple(args.dart), labels=LabelSource.EXPERT)
    training: dict[str, Any] = {}
    if args.epochs is not None:
        training["epochs"] = args.epochs
    if args.control_weights is not None:
        training["loss"] = dataclasses.replace(base.training.loss, control_weights=args.control_weights)
    if args.parameter_features is not None:
        training["parameter_features"] = args.parameter_features == "on"
    if args.measurement_inputs != "profile":
        training["measurement_inputs"] = args.measurement_inputs
    dagger = base.dagger
    if args.dagger is not None:
        # The round size alone: the profile's rounds, share and repeats stay.
        dagger = (None if args.dagger == 0 else DaggerStage(args.dagger) if base.dagger is None
                  else dataclasses.replace(base.dagger, episodes=args.dagger))
    if args.dagger_expert_share is not None:
        if dagger is None:
            raise UsageError("--dagger-expert-share: there is no DAgger stage (--dagger 0, or none in the profile)")
        dagger = dataclasses.replace(dagger, expert_share=args.dagger_expert_share)
    if args.dagger_drop_repeats is not None:
        if dagger is None:
            raise UsageError("--dagger-drop-repeats: there is no DAgger stage (--dagger 0, or none in the profile)")
        dagger = dataclasses.replace(dagger, drop_repeats=args.dagger_drop_repeats == "on")
    if args.dagger_rounds is not None:
        if dagger is None:
            raise UsageError("--dagger-rounds: there is no DAgger stage (--dagger 0, or none in the profile)")
        dagger = dataclasses.replace(dagger, rounds=args.dagger_rounds)
    if args.dagger_driver is not None and dagger is None:
        raise UsageError("--dagger-driver: there is no DAgger stage (--dagger 0, or none in the profile)")
    return TrainingSetup(dataclasses.replace(base.dataset, **data), dataclasses.replace(base.training, **training),
                         dagger)


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
        for flag in ("scenarios", "workers", "dagger_rounds"):
            if getattr(args, flag) is not None and getattr(args, flag) < 1:
                raise UsageError(f"--{flag.replace('_', '-')}: must be >= 1, got {getattr(args, flag)}")
        if args.dagger is not None and args.dagger < 0:
            raise UsageError(f"--dagger: must be >= 0, got {args.dagger}")
        if args.dagger_driver is not None and args.dagger_driver not in args.methods:
            raise UsageError(f"--dagger-driver: {args.dagger_driver!r} is not one of --methods {args.methods}")
        share = args.dagger_expert_share
        if share is not None and not 0.0 <= share < 1.0:
            raise UsageError(f"--dagger-expert-share: must be in [0, 1), got {share}")
        if args.judge is not None:
            defaults = vars(parser.parse_args(["--world", args.world]))
            changed = [name for name, value in vars(args).items() if name not in JUDGE_FLAGS and value != defaults[name]]
            if changed:
                raise UsageError(f"--judge: --{changed[0].replace('_', '-')} does not apply (the models are trained)")
            return judge_again(args)
        setups = [setup_of(args, method) for method in args.methods]
        return _run(args, setups)
    except (UsageError, ValueError) as error:  # bad flags, or a data set too small to train on
        print(f"error: {one_line(str(error))}", file=sys.stderr)
        return EXIT_USAGE


def _data_record(splits: Any) -> dict[str, Any]:
    """A data set's key and split sizes, as the document records them per trained model."""
    return {"key": splits.key, "train": len(splits.train), "validation": len(splits.validation)}


def _dagger_round(args: argparse.Namespace, setups: Sequence[TrainingSetup], stages: Sequence[Sequence[TrainedModel]],
                  cache: Path, executor: Executor) -> tuple[list[TrainedModel], list[dict[str, Any]]]:
    """The setups' next DAgger round: each method's model of the stage before (``stages``, one
    list per setup, the first stage's model first) drives the round's new episodes, and the
    method is trained again, from scratch, on its expert episodes plus every round's so far.
    Returns the new models and their data sets (:func:`_data_record`), in the setups' order."""
    round_ = len(stages[0])
    name = dagger_stage_name(round_)
    started, round_setups, records = time.perf_counter(), [], []
    keys = {models[0].method: [model.key for model in models] for models in stages}
    for setup, models in zip(setups, stages):
        setup = setup.dagger_round(keys[args.dagger_driver or models[0].method], args.dagger_driver)
        splits = prepare_training_data(setup.dataset, cache, executor=executor,
                                       learner=learner_factory(cache, args.world, None))
        print(f"{name} data {models[0].method} {splits.key}: train {len(splits.train)} / validation "
              f"{len(splits.validation)} samples", flush=True)
        round_setups.append(setup)
        records.append(_data_record(splits))
    print(f"{name} data {(time.perf_counter() - started) / 60:.1f} min", flush=True)
    started = time.perf_counter()
    trained = executor.map(train_job, [TrainingJob(s, str(cache)) for s in round_setups], f"train {name}")
    for model in trained:
        best = min(model.log, key=lambda entry: entry["val_loss"])
        print(f"{model.method}/{name}: best validation {best['val_loss']:.4g} at epoch {int(best['epoch'])}", flush=True)
    print(f"{name} training {(time.perf_counter() - started) / 60:.1f} min", flush=True)
    return trained, records


def _run(args: argparse.Namespace, setups: Sequence[TrainingSetup]) -> int:
    with Executor("process", args.workers, progress=False) as executor:
        return _run_on(args, setups, executor)


def _run_on(args: argparse.Namespace, setups: Sequence[TrainingSetup], executor: Executor) -> int:
    cache = Path(args.cache)
    started = time.perf_counter()
    splits = prepare_training_data(setups[0].dataset, cache, executor=executor)
    data_s = time.perf_counter() - started
    print(f"data {splits.key}: train {len(splits.train)} / validation {len(splits.validation)} samples, "
          f"{data_s / 60:.1f} min", flush=True)
    started = time.perf_counter()
    models = executor.map(train_job, [TrainingJob(s.first_stage, str(cache)) for s in setups], "train")
    train_s = time.perf_counter() - started
    for model in models:
        best = min(model.log, key=lambda entry: entry["val_loss"])
        errors = (f", ADE {best['val_ade_m']:.2f} m, FDE {best['val_fde_m']:.2f} m" if "val_ade_m" in best else "")
        print(f"{model.method}: {len(model.log)} epochs, best validation {best['val_loss']:.4g} at epoch "
              f"{int(best['epoch'])}{errors}{' (cached)' if model.cache_hit else ''}", flush=True)
    print(f"training {train_s / 60:.1f} min", flush=True)
    # Every judged model by its label (METHOD, METHOD/dagger, METHOD/dagger2, ...) with its data set.
    judged = {model.method: (model, _data_record(splits)) for model in models}
    stages = [[model] for model in models]
    for round_ in range(1, setups[0].dagger_rounds + 1):  # the flags give every method the same stages
        trained, records = _dagger_round(args, setups, stages, cache, executor)
        judged.update({f"{model.method}/{dagger_stage_name(round_)}": (model, record)
                       for model, record in zip(trained, records)})
        for models_of_setup, model in zip(stages, trained):
            models_of_setup.append(model)
    rows = judge(args, {label: (m.method, m.path) for label, (m, _) in judged.items()}, args.seed, executor)
    if args.out is not None:
        write_document(args, {"flags": dict(vars(args)), "dataset": splits.key,
                              "samples": {"train": len(splits.train), "validation": len(splits.validation)},
                              "datasets": {label: record for label, (_, record) in judged.items()},
                              "models": {label: m.key for label, (m, _) in judged.items()},
                              "logs": {label: list(m.log) for label, (m, _) in judged.items()}}, rows)
    return 0


if __name__ == "__main__":
    sys.exit(main())
