"""The catalogue of planning methods: one row per method.

Everything else that names methods derives from this table: the solvers' registry (which module
registers a backend), the command lines' choices, the studies' method lists and the models they
train, the policy's output and loss, and the reports' colours, labels and order. Adding a method
is one row here and its planner factory (``solvers.register``).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum


class Family(str, Enum):
    """How a method plans."""

    EXPERT = "expert"  # the simulator's own expert (DWA, rule-based driver); not a planner
    DIRECT = "direct"  # an NLP solver from the parameters alone
    LEARNED = "learned"  # a trained network (possibly with completion and correction)
    HYBRID = "hybrid"  # a learned plan refined by an NLP solver
    SAFETY_LAYER = "safety layer"  # a plan projected onto the linearised constraints


class SolverOptions(str, Enum):
    """Which options dataclass a planner factory takes as ``options=``."""

    NONE = "none"
    IPOPT = "ipopt"  # solvers.IpoptOptions
    FATROP = "fatrop"  # solvers.FatropOptions
    QP = "qp"  # solvers.QpOptions


class PolicyOutput(str, Enum):
    """What a learned method's network outputs."""

    TRAJECTORY = "trajectory"  # the whole y (states and controls), in the frame of x_init
    CONTROLS = "controls"  # bounded controls, completed through the dynamics


@dataclass(frozen=True)
class MethodSpec:
    """One method: how it plans, what it needs, and how reports show it."""

    name: str
    family: Family
    label: str  # in reports and tables
    colour: str  # hex; Paul Tol's colour-blind-safe schemes ("muted" first), black for the expert
    backend_module: str | None = None  # the module that registers its planner factory (imported on first use)
    trained_model: str | None = None  # the trained method whose checkpoint it plans with
    model_optional: bool = False  # plans without a model too (qp: it then corrects the warm start)
    options: SolverOptions = SolverOptions.NONE
    # Learned methods that are trained (trained_model == name): what the network outputs, whether
    # the training loss has the soft constraint terms, whether plans are corrected at test time.
    output: PolicyOutput | None = None
    soft_loss: bool = False
    corrects: bool = False
    # Raised when a change to the method's training makes its earlier models wrong: it enters the
    # model cache key (from 1), so none of them is reused. IL 1: it regresses the car's speed too.
    training_revision: int = 0

    @property
    def needs_model(self) -> bool:
        """A checkpoint is required to build the planner."""
        return self.trained_model is not None and not self.model_optional

    @property
    def is_planner(self) -> bool:
        """Built by ``solvers.make_planner`` (every method but the expert)."""
        return self.backend_module is not None


_IPOPT, _FATROP, _LEARNED = "solvers.ipopt", "solvers.fatrop", "solvers.learned"
METHODS: dict[str, MethodSpec] = {spec.name: spec for spec in (
    MethodSpec("expert", Family.EXPERT, "expert", "#000000"),
    MethodSpec("ipopt", Family.DIRECT, "IPOPT", "#332288", _IPOPT, options=SolverOptions.IPOPT),
    MethodSpec("ipopt-soft", Family.DIRECT, "IPOPT (soft)", "#88CCEE", _IPOPT, options=SolverOptions.IPOPT),
    # The FATROP rows take orange, red and blue from Tol's "vibrant" scheme (the muted one is used up).
    MethodSpec("fatrop", Family.DIRECT, "FATROP", "#EE7733", _FATROP, options=SolverOptions.FATROP),
    MethodSpec("fatrop-soft", Family.DIRECT, "FATROP (soft)", "#CC3311", _FATROP, options=SolverOptions.FATROP),
    MethodSpec("qp", Family.SAFETY_LAYER, "QP on DKM", "#DDCC77", "solvers.qp", trained_model="dkm",
               model_optional=True, options=SolverOptions.QP),
    MethodSpec("il", Family.LEARNED, "IL", "#CC6677", _LEARNED, trained_model="il", output=PolicyOutput.TRAJECTORY,
               training_revision=1),
    MethodSpec("sl", Family.LEARNED, "SL", "#AA4499", _LEARNED, trained_model="sl", output=PolicyOutput.TRAJECTORY,
               soft_loss=True),
    MethodSpec("dkm", Family.LEARNED, "DKM", "#999933", _LEARNED, trained_model="dkm", output=PolicyOutput.CONTROLS),
    MethodSpec("dkm-corr", Family.LEARNED, "DKM≤", "#44AA99", _LEARNED, trained_model="dkm",
               output=PolicyOutput.CONTROLS, corrects=True),
    MethodSpec("dcil", Family.LEARNED, "DCIL", "#117733", _LEARNED, trained_model="dcil",
               output=PolicyOutput.CONTROLS, soft_loss=True, corrects=True),
    MethodSpec("hybrid", Family.HYBRID, "hybrid", "#882255", _LEARNED, trained_model="dcil",
               options=SolverOptions.IPOPT),
    MethodSpec("hybrid-soft", Family.HYBRID, "hybrid (soft)", "#BBBBBB", _LEARNED, trained_model="dcil",
               options=SolverOptions.IPOPT),
    MethodSpec("hybrid-fatrop", Family.HYBRID, "hybrid (FATROP)", "#0077BB", _LEARNED, trained_model="dcil",
               options=SolverOptions.FATROP),
)}

# The paper's method: the closed-loop study pairs every other planner with trained models against it.
REFERENCE_METHOD = "dcil"
PLANNER_METHODS = tuple(name for name, spec in METHODS.items() if spec.is_planner)
# The methods a model is trained for (the others plan with one of theirs), in catalogue order.
TRAINED_METHODS = tuple(name for name, spec in METHODS.items() if spec.trained_model == name)
# What a checkpoint of each trained method can plan as (a DKM checkpoint also serves DKM<=).
POLICY_METHODS = tuple(name for name, spec in METHODS.items() if spec.family is Family.LEARNED)


def method_spec(name: str) -> MethodSpec:
    """The catalogue row of ``name``; unknown names raise ``ValueError`` listing the known ones."""
    if name not in METHODS:
        raise ValueError(f"unknown method {name!r}; expected one of {', '.join(METHODS)}")
    return METHODS[name]


def methods_of(*families: Family) -> tuple[str, ...]:
    """The catalogue's methods of these families, in catalogue order."""
    return tuple(name for name, spec in METHODS.items() if spec.family in families)
