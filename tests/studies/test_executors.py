"""Executors give the serial results, survive a dying worker, and studies resume."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

import studies.framework.episodes
from studies import infeasible_start
from studies.framework.collect import error_lines, group, worlds_section
from studies.framework.executors import Executor, PersistedTask, run_persisted
from studies.worlds import study_world

from .conftest import RERUN_WORLDS, world_part


def square(x: int) -> int:
    return x * x


def die_once(task: tuple[str, int]) -> int:
    """Kills its worker process the first time it is called (a marker file remembers)."""
    marker, value = task
    if value == 3 and not os.path.exists(marker):
        Path(marker).write_text("died")
        os._exit(1)
    return value * 10


def worker_pid(_: int) -> int:
    return os.getpid()


@pytest.mark.parametrize("kind", ["serial", "process", "dask"])
def test_every_executor_keeps_the_task_order(kind):
    with Executor(kind, workers=2, progress=False) as executor:
        assert executor.map(square, list(range(7)), "squares") == [x * x for x in range(7)]


def test_one_worker_runs_here_unless_a_pool_is_asked_for():
    """One worker runs the tasks in this process; ``serial_when_one_worker=False`` (the runtime
    study's pool of one) starts a single worker process instead."""
    with Executor("process", workers=1, progress=False) as executor:
        assert set(executor.map(worker_pid, list(range(4)), "here")) == {os.getpid()}
    with Executor("process", workers=1, progress=False, serial_when_one_worker=False) as executor:
        pids = executor.map(worker_pid, list(range(4)), "pool")
    assert len(set(pids)) == 1 and os.getpid() not in pids


def test_one_process_pool_serves_every_map_until_closed():
    """A study's phases share the workers (each builds its solvers once); close ends them."""
    with Executor("process", workers=2, progress=False) as executor:
        first = set(executor.map(worker_pid, list(range(8)), "first"))
        second = set(executor.map(worker_pid, list(range(8)), "second"))
        assert second <= first and os.getpid() not in first
    assert executor._pool is None
    with executor:  # a closed executor starts a new pool when asked again
        assert set(executor.map(worker_pid, list(range(4)), "third")).isdisjoint(first)


@pytest.mark.parametrize("kind", ["process", "dask"])
def test_a_dead_worker_is_replaced_and_its_task_rerun(kind, tmp_path):
    marker = str(tmp_path / "marker")
    with Executor(kind, workers=2, progress=False) as executor:
        results = executor.map(die_once, [(marker, i) for i in range(6)], "tasks")
        assert results == [i * 10 for i in range(6)]
        assert Path(marker).exists()  # the worker really died once
        assert executor.map(square, [1, 2, 3], "after") == [1, 4, 9]  # the replaced pool goes on


def _running(pid: int) -> bool:
    """Whether process ``pid`` exists and is not a zombie (a container's init may not reap one)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return False


@pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="reads process states from /proc")
def test_workers_exit_when_the_process_that_started_them_is_killed():
    # A study killed from outside cannot shut its pool down; its workers must not go on as orphans.
    script = textwrap.dedent("""
        import time
        from studies.framework.executors import Executor
        pool = Executor("process", 2, progress=False)._worker_pool()
        futures = [pool.submit(time.sleep, 300) for _ in range(2)]  # tasks that outlive the parent
        print(*pool._processes, flush=True)
        time.sleep(300)
    """)
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    try:
        workers = [int(pid) for pid in parent.stdout.readline().split()]
        assert len(workers) == 2 and all(_running(pid) for pid in workers)
    finally:
        parent.kill()
        parent.wait()
    deadline = time.monotonic() + 60  # a worker still importing torch checks once it has
    while any(_running(pid) for pid in workers) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(_running(pid) for pid in workers)


def test_unknown_executor_and_stray_scheduler_are_errors():
    with pytest.raises(ValueError, match="--executor"):
        Executor("cluster")
    with pytest.raises(ValueError, match="--scheduler"):
        Executor("process", scheduler="tcp://localhost:8786")


def test_persisted_results_are_reused_and_never_partial(tmp_path):
    path = tmp_path / "r.pkl"
    assert run_persisted(PersistedTask(square, 4, str(path))) == 16
    assert run_persisted(PersistedTask(square, 5, str(path))) == 16  # stored: not run again
    path.write_bytes(b"garbage")
    assert run_persisted(PersistedTask(square, 5, str(path))) == 25  # damaged: run again
    assert not list(tmp_path.glob("*.tmp"))


class Interrupted(Exception):
    pass


def test_an_interrupted_study_resumes_with_the_same_results(smoke_runs, study_cache, tmp_path, monkeypatch):
    cache, arguments = study_cache, ["--profile", "smoke", "--quiet", "--executor", "serial", *RERUN_WORLDS]
    reference = smoke_runs["infeasible_start"]
    original, calls = studies.framework.episodes.run_episode_task, []

    def interrupted_after_five(task):
        if len(calls) == 5:
            raise Interrupted
        calls.append(task)
        return original(task)

    out = tmp_path / "resumed"
    monkeypatch.setattr(studies.framework.episodes, "run_episode_task", interrupted_after_five)
    with pytest.raises(Interrupted):
        infeasible_start.main(arguments + ["--out", str(out), "--cache", str(cache)])
    assert not (out / "results.json").exists()
    assert len(list((out / ".work" / "episodes").glob("*.pkl"))) == 5

    def counting(task):
        calls.append(task)
        return original(task)

    monkeypatch.setattr(studies.framework.episodes, "run_episode_task", counting)
    assert infeasible_start.main(arguments + ["--out", str(out), "--cache", str(cache)]) == 0
    # One smoke start in the one world.
    total = len(json.loads((reference / "config.json").read_text())["config"]["methods"])
    assert len(calls) == total  # 5 before the interruption, the rest after: none twice
    assert world_part(json.loads((out / "results.json").read_text())) == world_part(
        json.loads((reference / "results.json").read_text()))
    assert not (out / ".work").exists()


@pytest.mark.parametrize("kind", ["process", "dask"])
def test_parallel_executors_give_the_serial_results(kind, smoke_runs, study_cache, tmp_path):
    serial = smoke_runs["infeasible_start"]  # run with --executor serial
    assert infeasible_start.main(["--profile", "smoke", "--quiet", "--executor", kind, "--workers", "2",
                                  "--out", str(tmp_path), "--cache", str(study_cache), *RERUN_WORLDS]) == 0
    assert world_part(json.loads((tmp_path / "results.json").read_text())) == world_part(
        json.loads((serial / "results.json").read_text()))


def test_a_planner_that_raises_is_a_counted_failure_not_a_crash(monkeypatch):
    class Exploding:
        name, observation_spec = "ipopt", None

        def plan(self, instance, warm_start=None):
            raise RuntimeError("solver blew up")

    monkeypatch.setattr(studies.framework.episodes, "make_planner", lambda *args, **kwargs: Exploding())
    scenario = study_world("robot").scenario(0, time_limit_s=1.0)
    result = studies.framework.episodes.run_episode_task(studies.framework.episodes.EpisodeTask(scenario, "ipopt"))
    assert result.row["outcome"] == "planner_error" and result.row["planner_error"]
    assert "solver blew up" in result.row["error"] and result.row["goal_reached"] is False
    section = worlds_section(group([result]))
    assert section["robot"]["methods"]["ipopt"]["metrics"]["planner_error"]["mean"] == 1.0
    assert "planner error" in error_lines(section)[0]


@pytest.mark.parametrize("world, fields, name", [
    ("driving", {"route_length_m": -1.0}, "route_length"), ("driving", {"lateral_offset_m": float("nan")}, "lateral_offset_m"),
    ("robot", {"time_limit_s": 0.0}, "time_limit_s"), ("robot", {"margin_depth_m": -0.1}, "margin_depth_m"),
    ("parking", {"margin_depth_m": float("inf")}, "margin_depth_m"),
])
def test_scenarios_validate_their_fields(world, fields, name):
    with pytest.raises(ValueError, match=name):
        study_world(world).scenario(0, **fields)
    with pytest.raises(ValueError, match="method"):
        studies.framework.episodes.EpisodeTask(study_world("robot").scenario(0), "magic")


def test_a_scenario_takes_its_own_worlds_start_only():
    driving = study_world("driving").scenario(3, route_length_m=50.0)
    with pytest.raises(ValueError, match="Scenario.start must be"):
        studies.framework.episodes.Scenario("robot", 3, {"margin_depth_m": 0.1})
    # Its world's suite checks the start's type wherever it reads it.
    with pytest.raises(ValueError, match="Scenario.start of a robot scenario must be a MarginStart"):
        studies.framework.episodes.environment(dataclasses.replace(driving, world="robot"))
    with pytest.raises(TypeError, match="town_seed"):
        study_world("robot").scenario(0, town_seed=1)  # a field of another world's start
    # Its record is flat, every field of both original worlds in it, and gives the scenario back.
    record = driving.as_record()
    assert list(record) == ["world", "seed", "town_seed", "route_length_m", "lateral_offset_m", "heading_offset_rad",
                            "start_speed", "margin_depth_m", "time_limit_s"]
    assert record["route_length_m"] == 50.0 and record["margin_depth_m"] == 0.0
    assert study_world("driving").scenario_of_record(record) == driving
