"""Trained weights do not depend on how many threads the caller had (so neither on the executor)."""

from __future__ import annotations

from dataclasses import replace

import torch

from dcil_opt.training import load_checkpoint
from studies.framework.models import trained_model
from studies.framework.profiles import training_setup


def test_trained_model_weights_do_not_depend_on_the_callers_threads(tmp_path):
    setup = training_setup("robot", "il", "smoke")
    setup = replace(setup, training=replace(setup.training, epochs=1))
    threads, states = torch.get_num_threads(), []
    try:
        for caller_threads in (1, 2):
            torch.set_num_threads(caller_threads)
            model = trained_model(setup, tmp_path)
            assert not model.cache_hit
            states.append(load_checkpoint(model.path)[0].state_dict())
            assert torch.get_num_threads() == caller_threads  # restored
            model.path.unlink()  # train again (on the cached data) with the other thread count
    finally:
        torch.set_num_threads(threads)
    for name, value in states[0].items():
        assert torch.equal(value, states[1][name]), name
