"""A study's episode tasks name only the model their method plans with, so a task's stored result
(its content hash) does not depend on which other methods the run trains."""

from __future__ import annotations

from types import SimpleNamespace

from studies.closed_loop import episode_tasks
from studies.framework.episodes import MODEL_OF
from studies.framework.runner import task_key
from studies.worlds import study_world


class _Run:
    """What episode_tasks asks of a study run: its seeds, the setups, and their trained models."""

    options = SimpleNamespace(seeds=(0, 1))

    def setup(self, world, method, seed, norm):
        return SimpleNamespace(dataset=SimpleNamespace(world=world), training=SimpleNamespace(seed=seed, method=method))

    def train(self, setups):
        return [SimpleNamespace(path=f"/models/{s.training.method}-seed{s.training.seed}.pt", method=s.training.method)
                for s in setups]


def test_tasks_name_their_own_model_only_and_keep_their_keys_whatever_else_is_trained():
    starts = [study_world("robot").scenario(k, 5.0) for k in range(2)]
    methods = ("ipopt", "il", "dkm-corr", "hybrid")
    tasks, _ = episode_tasks(_Run(), starts, methods, ("il", "dkm", "dcil"), with_expert=True)
    more_trained, _ = episode_tasks(_Run(), starts, methods, ("il", "dkm", "dcil", "sl"), with_expert=True)
    for task in tasks:
        if task.method in MODEL_OF:
            model = MODEL_OF[task.method]
            assert task.models == {model: f"/models/{model}-seed{task.seed}.pt"}
        else:
            assert task.models == {} and task.seed == 0
    assert [task_key(t) for t in tasks] == [task_key(t) for t in more_trained]
    assert len(tasks) == len(starts) * (1 + 1 + 3 * 2)  # expert, ipopt once; the learned ones per seed
