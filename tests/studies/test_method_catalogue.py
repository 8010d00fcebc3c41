"""The method catalogue is the one table the registry, the CLIs, the studies and the reports read."""

import subprocess
import sys

import pytest

from dcil_opt.methods import METHODS, PLANNER_METHODS, TRAINED_METHODS, Family, method_spec, methods_of
from reports import method_colour, method_label, method_sort_key
from solvers import MODEL_METHODS, OPTIONAL_MODEL_METHODS, available_planners, make_planner
from studies.framework.episodes import ALL_METHODS, MODEL_OF, EpisodeTask
from studies.tools import diagnose, train
from studies.worlds import study_world


def test_every_planner_of_the_catalogue_is_registered_and_nothing_else():
    assert set(available_planners()) == set(PLANNER_METHODS)
    assert "expert" not in PLANNER_METHODS and METHODS["expert"].family is Family.EXPERT


def test_what_a_method_needs_comes_from_its_row():
    assert MODEL_METHODS == tuple(m for m in PLANNER_METHODS if METHODS[m].needs_model)
    assert OPTIONAL_MODEL_METHODS == ("qp",)
    assert TRAINED_METHODS == ("il", "sl", "dkm", "dcil")
    # Every method that plans with a model names one that is trained.
    assert set(MODEL_OF.values()) == set(TRAINED_METHODS)
    assert MODEL_OF["dkm-corr"] == MODEL_OF["qp"] == "dkm" and MODEL_OF["hybrid"] == "dcil"
    assert methods_of(Family.DIRECT) == ("ipopt", "ipopt-soft", "fatrop", "fatrop-soft")
    assert methods_of(Family.HYBRID) == ("hybrid", "hybrid-soft", "hybrid-fatrop")


def test_the_studies_and_command_lines_list_the_catalogue():
    assert ALL_METHODS == PLANNER_METHODS
    assert diagnose.METHODS == train.TRAINABLE == TRAINED_METHODS
    assert tuple(train.build_parser()._option_string_actions["--method"].choices) == TRAINED_METHODS


def test_reports_take_colour_label_and_order_from_the_catalogue():
    assert [method_colour(m) for m in METHODS] == [spec.colour for spec in METHODS.values()]
    assert len({spec.colour for spec in METHODS.values()}) == len(METHODS)
    assert method_label("dkm-corr") == "DKM≤" and method_label("dcil/squared") == "DCIL/squared"
    with pytest.raises(ValueError, match="unknown method 'my-planner'"):  # a method is added by its row
        method_label("my-planner")
    assert sorted(reversed(list(METHODS)), key=method_sort_key) == list(METHODS)


def test_unknown_methods_are_refused_with_the_known_ones_named():
    with pytest.raises(ValueError, match="unknown method 'nope'.*dcil"):
        method_spec("nope")
    with pytest.raises(ValueError, match="EpisodeTask.method: unknown method 'nope'"):
        EpisodeTask(study_world("robot").scenario(0), "nope")
    with pytest.raises(KeyError, match="unknown method 'nope'"):
        make_planner("nope")


def test_the_qp_layer_without_a_model_loads_no_torch():
    code = ("import sys; from solvers import make_planner; p = make_planner('qp'); "
            "assert type(p).__name__ == 'QpSafetyLayer'; assert 'torch' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)
