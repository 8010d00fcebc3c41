"""Every world has a suite in each layer, and the studies reach a world only through them."""

import dataclasses
import json

import jsonschema
import numpy as np
import pytest

from dcil_opt import WORLDS
from sims.worlds import SIM_WORLDS, sim_world
from studies.framework.episodes import EpisodeTask, _error_result, environment, run_episode_task, scenario_label
from studies.framework.profiles import PROFILES, training_setup
from studies.framework.results import load_schema
from studies.framework.scenario import Scenario
from studies.worlds import STUDY_WORLDS, study_world


def test_the_three_registries_name_the_same_worlds_in_the_same_order():
    assert list(WORLDS) == list(SIM_WORLDS) == list(STUDY_WORLDS)
    for name in WORLDS:
        assert sim_world(name).name == study_world(name).name == name
        assert type(sim_world(name).structure()) is WORLDS[name]


def test_unknown_worlds_are_refused_naming_the_known_ones():
    for lookup in (sim_world, study_world):
        with pytest.raises(ValueError, match="unknown world 'moon'.*robot"):
            lookup("moon")
    with pytest.raises(ValueError, match="Scenario.world must be one of"):
        Scenario("moon", 0, study_world("robot").start_type())


@pytest.mark.parametrize("world", list(STUDY_WORLDS))
def test_a_suites_scenarios_make_environments_whose_labels_are_unique(world):
    suite = study_world(world)
    for profile in PROFILES:
        starts = suite.closed_loop_scenarios(profile) + suite.infeasible_starts(profile)
        assert starts and all(s.world == world for s in starts)
        labels = [scenario_label(s) for s in suite.infeasible_starts(profile)]
        assert len(set(labels)) == len(labels)
    scenario = suite.test_scenario(3, time_limit_s=5.0, length_m=60.0)
    env = environment(scenario)
    assert env.sim_dt > 0 and np.all(np.isfinite(env.initial_state()))
    assert scenario_label(scenario).startswith(world)
    assert suite.start_offset(suite.infeasible_starts("smoke")[0]) > 0
    assert set(suite.panel_scene(env)) <= {"boundaries", "obstacles", "paths"}


@pytest.mark.parametrize("world", list(STUDY_WORLDS))
def test_a_profile_takes_the_world_suites_sizes_loss_and_raster(world):
    suite = study_world(world)
    for profile in PROFILES:
        setup = training_setup(world, "dcil", profile)
        sizes = suite.sizes[profile]
        assert (setup.dataset.n_episodes, setup.dataset.sample_every, setup.training.epochs) == (
            sizes.episodes, sizes.sample_every, sizes.epochs)
        assert setup.dataset.raster_spec == suite.raster(sizes.image_px)
        assert setup.training.loss == suite.loss and setup.training.correction.step_size == suite.correction_step
        assert set(suite.metrics) >= {suite.rate, suite.score}
        assert [metric for _, metric in suite.key_metrics] and set(suite.expert_relative.values()) <= set(suite.metrics)


@pytest.mark.parametrize("world", list(SIM_WORLDS))
def test_a_failed_episode_has_the_same_typed_row_as_a_finished_one(world):
    """Both rows come from one EpisodeRow with the world's metrics record; the failed one adds the
    planner error's message. Both follow the results schema's episode row."""
    suite = sim_world(world)
    assert type(suite.failed_episode_metrics()) is suite.metrics_type
    assert study_world(world).rate in {f.name for f in dataclasses.fields(suite.metrics_type)}
    task = EpisodeTask(study_world(world).test_scenario(0, time_limit_s=0.5, length_m=40.0), "expert")
    finished = run_episode_task(task).row
    failed = _error_result(task, environment(task.scenario), "RuntimeError: boom").row
    assert set(failed) == set(finished) | {"error"}
    assert failed["failure"] == "planner_error" and failed["planner_error"] and not finished["planner_error"]
    episode = jsonschema.Draft202012Validator(load_schema()).evolve(schema=load_schema()["$defs"]["episode"])
    for row in (finished, failed):
        episode.validate(json.loads(json.dumps(row, default=float)))
    with pytest.raises(TypeError, match="metrics"):
        dataclasses.replace(_row_of(task), metrics=object())


def _row_of(task):
    from studies.framework.records import EpisodeRow, EpisodeTiming

    return EpisodeRow("id", 0, "expert", "expert", task.scenario.world, task.scenario, "goal", 0, 0.0, "expert",
                      False, False, 0, 0, False, 0.0, 0.0, 0.0, True, 0.0, EpisodeTiming(0.0, None, None),
                      sim_world(task.scenario.world).failed_episode_metrics())
