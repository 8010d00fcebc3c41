"""A wall-clock bound on a whole planning call: reading the instance, building the structure and
solving, not only IPOPT's own time (``python -m solvers --time-limit``).

Inside :func:`wall_clock_limit`, Python work past the deadline is interrupted by ``SIGALRM``
(raising :class:`DeadlineExceeded`), and the native solvers are stopped from within: IPOPT through
an iteration callback (:class:`DeadlineCallback`, status ``User_Requested_Stop``), OSQP through its
time limit (:func:`remaining_s`). While a native solver runs (:func:`native_section`) the alarm
only leaves it to the solver's own stop, so a solution is never lost half-way back to Python.
"""

from __future__ import annotations

import contextlib
import math
import signal
import threading
import time
from typing import Iterator

import casadi as ca

_state = {"expires": math.inf, "native": 0, "armed": False}
# After a native solver stopped at the deadline, the Python that reads its answer back gets this
# long (s) before the alarm interrupts it.
READ_BACK_GRACE_S = 1.0


class DeadlineExceeded(BaseException):
    """The wall-clock limit passed while Python work (e.g. building a structure) was running (a
    BaseException, like KeyboardInterrupt, so that no ``except Exception`` on the way swallows it)."""


def remaining_s() -> float:
    """Seconds left before the current deadline (infinity outside :func:`wall_clock_limit`)."""
    return _state["expires"] - time.monotonic()


def expired() -> bool:
    return remaining_s() <= 0.0


def _on_alarm(signum, frame) -> None:
    if not _state["armed"]:  # the limit's block is ending: nothing left to interrupt
        return
    if _state["native"]:  # the solver stops itself; its answer is read back within the grace
        signal.setitimer(signal.ITIMER_REAL, READ_BACK_GRACE_S)
        return
    # Again soon, should this one be swallowed (raised inside a __del__, it is only printed).
    signal.setitimer(signal.ITIMER_REAL, 0.1)
    raise DeadlineExceeded("the wall-clock limit passed")


@contextlib.contextmanager
def wall_clock_limit(seconds: float) -> Iterator[None]:
    """Bound the enclosed work to ``seconds`` of wall time (``SIGALRM``: main thread only; in other
    threads the native solvers still stop at the deadline)."""
    previous = _state["expires"], _state["armed"]
    _state["expires"] = time.monotonic() + seconds
    main_thread = threading.current_thread() is threading.main_thread()
    previous_handler = None
    try:
        if main_thread:
            previous_handler = signal.signal(signal.SIGALRM, _on_alarm)
            _state["armed"] = True
            signal.setitimer(signal.ITIMER_REAL, max(seconds, 1e-3))
        yield
    finally:
        _state["armed"] = False  # first: an alarm from here on interrupts nothing
        if main_thread:
            signal.setitimer(signal.ITIMER_REAL, 0.0)
            if previous_handler is not None:
                signal.signal(signal.SIGALRM, previous_handler)
        _state["expires"], _state["armed"] = previous


@contextlib.contextmanager
def native_section() -> Iterator[None]:
    """Mark a call into a native solver that stops itself at the deadline."""
    _state["native"] += 1
    try:
        yield
    finally:
        _state["native"] -= 1


class DeadlineCallback(ca.Callback):
    """IPOPT's iteration callback: asks IPOPT to stop once the current deadline has passed (keep it
    alive as long as the ``nlpsol`` that calls it)."""

    def __init__(self, n_variables: int, n_constraints: int, n_parameters: int):
        ca.Callback.__init__(self)
        self._sizes = {"x": n_variables, "lam_x": n_variables, "g": n_constraints, "lam_g": n_constraints,
                       "lam_p": n_parameters, "f": 1}
        self.construct("deadline", {})

    def get_n_in(self) -> int:
        return ca.nlpsol_n_out()

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, index: int) -> str:
        return ca.nlpsol_out(index)

    def get_name_out(self, index: int) -> str:
        return "stop"

    def get_sparsity_in(self, index: int) -> ca.Sparsity:
        size = self._sizes.get(ca.nlpsol_out(index))
        return ca.Sparsity(0, 0) if size is None else ca.Sparsity.dense(size)

    def eval(self, arguments) -> list[int]:
        return [1 if expired() else 0]
