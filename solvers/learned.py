"""Learned planners (the catalogue's learned family: il, sl, dkm, dkm-corr, dcil) from a checkpoint, and
the hybrid.

A learned planner observes what its checkpoint's :class:`~dcil_opt.observation.ObservationSpec`
says. An instance without an observation gets one rendered from the instance itself
(:meth:`~dcil_opt.worlds.base.World.observe`); an explicit one is checked against the spec, and a
mismatch is an :class:`~dcil_opt.observation.ObservationError` naming the field.

At test time the correction runs on the generated CasADi gradient (:class:`FastCorrection`), not on
autograd; a test proves both give the same steps. A learned planner always returns its plan
(status ``solved``) with the violations measured on it. The hybrid hands DCIL's plan to an NLP
solver (IPOPT or FATROP) as primal warm start and as the reference of the imitation objective; when
the solver fails it returns DCIL's plan with status ``fallback`` and ``fallback_used``. When DCIL's
own plan fails (a non-finite network output) the solver is not run: the hybrid returns that plan,
its status, no iterations and ``diagnostics["solver_status"] == NOT_RUN``.
"""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from dcil_opt import Observation, Plan, ProblemInstance, SolveStatus
from dcil_opt.correction import shared_fast_correction
from dcil_opt.observation import ObservationSpec
from dcil_opt.methods import METHODS, POLICY_METHODS, PolicyOutput
from dcil_opt.policy import Policy
from dcil_opt.training import load_checkpoint

from .base import NOT_RUN, PlannerBase, register
from .fatrop import FatropOptions, FatropPlanner
from .ipopt import IpoptOptions, IpoptPlanner, SoftConstraints
from .multipliers import sqp_multipliers

# Warm-start settings for IPOPT handed primal and dual values of a near-solution (docs/design.md §5, "Hybrid").
HYBRID_IPOPT = IpoptOptions(warm_start_init_point=True, mu_init=1e-4, warm_start_bound_push=1e-6,
                            warm_start_mult_bound_push=1e-6)


class LearnedPlanner(PlannerBase):
    """A trained policy as a planner; ``method`` may turn a DKM checkpoint into DKM<= ("dkm-corr").
    ``correction_steps`` replaces the checkpoint's number of correction steps at test time (a
    correcting method only; the budget study's knob): the network is the same, only the steps differ."""

    def __init__(self, policy: Policy, method: str | None = None, correction_steps: int | None = None):
        if policy.observation_spec is None:
            raise ValueError("the policy has no observation spec (load it with load_checkpoint, or call "
                             "Policy.attach_observation with the raster it was trained on)")
        self.observation_spec: ObservationSpec = policy.observation_spec
        # Channels-last weights and images: the same numbers, and at batch 256 on one CPU core the
        # LeNet forward runs 1.7-2.1x and the ResNet 1.2-1.6x faster (batch 1: within the noise).
        self.policy = policy.to(memory_format=torch.channels_last)
        self.name = method or policy.method
        spec = METHODS.get(self.name)
        if spec is None or spec.name not in POLICY_METHODS or spec.trained_model != policy.method:
            raise ValueError(f"a {policy.method!r} checkpoint cannot serve as planner {self.name!r}")
        self.corrects = spec.corrects
        if correction_steps is not None and not self.corrects:
            raise ValueError(f"correction_steps: planner {self.name!r} does not correct its plans")
        if correction_steps is not None and (isinstance(correction_steps, bool) or not isinstance(correction_steps, int)
                                             or correction_steps < 0):
            raise ValueError(f"correction_steps: must be an integer >= 0, got {correction_steps!r}")
        # Control methods complete (and correct) through one generated function, shared by every
        # planner of this NLP and correction in the process; n_steps = 0 is the completion alone (DKM).
        correction = policy.config.correction
        if not self.corrects or correction_steps is not None:
            correction = replace(correction, n_steps=0 if not self.corrects else correction_steps)
        self.correction_steps = correction.n_steps
        self._fast = None if spec.output is PolicyOutput.TRAJECTORY else shared_fast_correction(policy.nlp, correction)

    @classmethod
    def from_checkpoint(cls, path: str | Path, method: str | None = None) -> "LearnedPlanner":
        policy, _, _ = load_checkpoint(path)
        return cls(policy, method)

    def _plan(self, instance: ProblemInstance, warm_start: Plan | None) -> Plan:
        return self._plan_many([instance])[0]

    def plan_batch(self, instances: Sequence[ProblemInstance], warm_starts=None) -> list[Plan]:
        started = time.perf_counter()
        plans = self._plan_many(list(instances))
        elapsed = (time.perf_counter() - started) / max(len(plans), 1)
        return [replace(plan, solve_time_s=elapsed) for plan in plans]

    def observe(self, instance: ProblemInstance) -> Observation:
        """The observation the network gets for ``instance``: the parts the instance lacks rendered
        from it, the parts it carries checked against the spec."""
        if instance.world != self.policy.world:
            # Names, not the worlds' reprs: a structure's repr holds every one of its parameters.
            detail = (" (the same kind, another structure: horizon, sizes or limits differ)"
                      if instance.world.name == self.policy.world.name else "")
            raise ValueError(f"planner {self.name!r}: the instance's {instance.world.name!r} world is not the "
                             f"{self.policy.world.name!r} world its checkpoint was trained for{detail}")
        given = instance.observation or Observation()
        if given.image is not None and given.measurement is not None:
            observation = given
        else:
            rendered = instance.world.observe(instance, self.observation_spec)
            observation = Observation(rendered.image if given.image is None else given.image,
                                      rendered.measurement if given.measurement is None else given.measurement,
                                      rendered.px_per_m if given.image is None else given.px_per_m,
                                      rendered.ego_row if given.image is None else given.ego_row)
        self.observation_spec.check(observation)
        return observation

    def _plan_many(self, instances: list[ProblemInstance]) -> list[Plan]:
        nlp = self.policy.nlp
        observations = [self.observe(instance) for instance in instances]
        images = torch.as_tensor(np.stack([o.image for o in observations])).contiguous(
            memory_format=torch.channels_last)
        measurements = torch.as_tensor(np.stack([o.measurement for o in observations]), dtype=torch.float32)
        p = np.stack([i.parameter_vector for i in instances])
        started = time.perf_counter()
        with torch.inference_mode():  # no autograd bookkeeping at all (the outputs leave torch)
            raw = self.policy.raw_output(images, measurements, torch.as_tensor(p))
            if self._fast is None:
                y = self.policy.decode(raw, torch.as_tensor(p), correct_now=False, create_graph=False).numpy()
            else:  # the generated function completes (and corrects) the controls itself
                controls = self.policy.bounded_controls(raw).numpy()
        network_time = time.perf_counter() - started
        completion_time = 0.0
        if self._fast is not None:
            started = time.perf_counter()
            _, y = self._fast(controls, p)
            completion_time = time.perf_counter() - started
        objectives, h, g = nlp.evaluate_plans(y, p)
        plans = []
        for k in range(len(instances)):
            states, controls = nlp.variables.split(y[k])
            # A network fed non-finite inputs (or diverged) returns NaN: a numerical error, not a plan.
            status = SolveStatus.SOLVED if np.all(np.isfinite(y[k])) else SolveStatus.NUMERICAL_ERROR
            plans.append(Plan(states, controls, status,
                              iterations=self.correction_steps,
                              objective=float(objectives[k]),
                              violations=nlp.violations_of(g[k], h[k]),
                              diagnostics={"network_time_s": network_time / len(instances),
                                           "completion_time_s": completion_time / len(instances)}))
        return plans


class HybridPlanner(PlannerBase):
    """DCIL's plan warm-starts an NLP solver (IPOPT, hard or soft, or FATROP) on min d(y_DCIL, y).

    DCIL gives a primal point only. When the caller's warm start carries multipliers (the previous
    step's solution) and there is a ``solver_with_duals`` (IPOPT with its warm-start options), that
    solver takes them. Without them (an episode's first step) the hard IPOPT hybrid with
    ``estimate_multipliers`` estimates them at DCIL's plan (:func:`solvers.multipliers.sqp_multipliers`);
    otherwise ``solver`` starts from the primal point with its own multiplier initialisation
    (FATROP always: it takes no multipliers). ``diagnostics["multipliers"]`` says which.
    """

    def __init__(self, learned: LearnedPlanner, solver: IpoptPlanner | FatropPlanner,
                 solver_with_duals: IpoptPlanner | None = None, task_weight: float = 0.0,
                 estimate_multipliers: bool = True, name: str | None = None):
        if learned.name != "dcil":
            raise ValueError(f"the hybrid needs a DCIL planner, got {learned.name!r}")
        self.learned, self.solver, self.task_weight = learned, solver, float(task_weight)
        self.solver_with_duals = solver_with_duals
        # The soft hybrid's solver also has the slacks' bound multipliers, which the estimate lacks.
        self.estimate_multipliers = estimate_multipliers and solver.soft is None and solver_with_duals is not None
        self.name = name or ("hybrid-soft" if solver.soft is not None else "hybrid")
        self.observation_spec = learned.observation_spec

    def _plan(self, instance: ProblemInstance, warm_start: Plan | None) -> Plan:
        proposal = self.learned.plan(instance)
        if not proposal.status.is_success:
            # Nothing to warm-start the solver with: DCIL's failure, and no solver iteration (its
            # correction steps are not the hybrid's iterations).
            return replace(proposal, iterations=0, diagnostics={**proposal.diagnostics, "solver_status": NOT_RUN,
                                                                "dcil_time_s": proposal.solve_time_s,
                                                                "multipliers": "none"})
        parameters = dict(instance.parameters)
        parameters["reference_states"] = proposal.states
        parameters["objective_weights"] = np.array([1.0, self.task_weight])
        reference_instance = ProblemInstance(instance.world, parameters)  # the solver reads p only
        dual = warm_start.dual if warm_start is not None and self.solver_with_duals is not None else None
        source = "none" if dual is None else "previous step"
        if dual is None and self.estimate_multipliers:
            dual = sqp_multipliers(reference_instance, proposal)
            source = "none" if dual is None else "estimated"
        start = Plan(proposal.states, proposal.controls, proposal.status, dual=dual)
        solver = self.solver if dual is None else self.solver_with_duals
        refined = solver.plan(reference_instance, start)
        diagnostics = {**refined.diagnostics, "dcil_violations": dict(proposal.violations),
                       "dcil_time_s": proposal.solve_time_s, "multipliers": source}
        if refined.status.is_success:
            return replace(refined, diagnostics=diagnostics)
        return replace(proposal, status=SolveStatus.FALLBACK, fallback_used=True,
                       iterations=refined.iterations,
                       diagnostics={**diagnostics, "solver_status": refined.status.value})


def _learned_factory(method: str):
    def factory(model: str | Path | None = None, policy: Policy | None = None,
                correction_steps: int | None = None) -> LearnedPlanner:
        if policy is None:
            if model is None:
                raise ValueError(f"method {method!r} needs --model PATH "
                                 "(a checkpoint of python -m studies.tools.train)")
            policy, _, _ = load_checkpoint(model)
        return LearnedPlanner(policy, method, correction_steps)

    factory.__doc__ = f"Learned planner {method!r} from a checkpoint."
    return factory


for _method in POLICY_METHODS:
    register(_method)(_learned_factory(_method))


@register("hybrid")
def _make_hybrid(model: str | Path | None = None, policy: Policy | None = None,
                 options: IpoptOptions | None = None, estimate_multipliers: bool = True) -> HybridPlanner:
    """DCIL + IPOPT with hard constraints; without the previous step's multipliers they are
    estimated at DCIL's plan (``estimate_multipliers``)."""
    return HybridPlanner(_learned_factory("dcil")(model, policy), IpoptPlanner(options),
                         IpoptPlanner(_with_warm_start(options)), estimate_multipliers=estimate_multipliers)


@register("hybrid-soft")
def _make_hybrid_soft(model: str | Path | None = None, policy: Policy | None = None,
                      options: IpoptOptions | None = None, soft: SoftConstraints | None = None) -> HybridPlanner:
    """DCIL + IPOPT with L1 slacks."""
    soft = soft or SoftConstraints()
    return HybridPlanner(_learned_factory("dcil")(model, policy), IpoptPlanner(options, soft),
                         IpoptPlanner(_with_warm_start(options), soft))


@register("hybrid-fatrop")
def _make_hybrid_fatrop(model: str | Path | None = None, policy: Policy | None = None,
                        options: FatropOptions | None = None) -> HybridPlanner:
    """DCIL + FATROP with hard constraints (from DCIL's primal point: FATROP takes no multipliers)."""
    return HybridPlanner(_learned_factory("dcil")(model, policy), FatropPlanner(options), name="hybrid-fatrop")


def _with_warm_start(options: IpoptOptions | None) -> IpoptOptions:
    """``options`` (or the defaults) with the hybrid's warm-start settings on top."""
    if options is None:
        return HYBRID_IPOPT
    warm = ("warm_start_init_point", "mu_init", "warm_start_bound_push", "warm_start_mult_bound_push")
    return replace(options, **{name: getattr(HYBRID_IPOPT, name) for name in warm})
