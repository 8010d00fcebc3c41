"""Layouts of the flat vectors an NLP works on: the decision vector y and the parameter vector p."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Iterable, Mapping

import math

import numpy as np

from .ops import Array, take_last


@dataclass(frozen=True)
class ParameterBlock:
    """One named block of the parameter vector p: its shape and what it holds (with units)."""

    name: str
    shape: tuple[int, ...]
    description: str = ""

    @property
    def size(self) -> int:
        return math.prod(self.shape)


class ParameterLayout:
    """An ordered set of :class:`ParameterBlock` packed into one flat vector p.

    ``pack`` turns named float arrays into p (NumPy, float64); ``unpack`` gives named views of a p of
    any backend, batched on leading axes (``p[..., block indices]``).
    """

    def __init__(self, blocks: Iterable[ParameterBlock]):
        self.blocks: dict[str, ParameterBlock] = {}
        self._index: dict[str, np.ndarray] = {}
        offset = 0
        for block in blocks:
            known = self.blocks.get(block.name)
            if known is not None:
                if known.shape != block.shape:
                    raise ValueError(
                        f"parameter block {block.name!r} declared with shapes {known.shape} "
                        f"and {block.shape}"
                    )
                continue
            self.blocks[block.name] = block
            self._index[block.name] = np.arange(offset, offset + block.size).reshape(block.shape)
            offset += block.size
        self.size = offset

    def __contains__(self, name: str) -> bool:
        return name in self.blocks

    def slice(self, name: str) -> slice:
        index = self._index[name].ravel()
        return slice(int(index[0]), int(index[-1]) + 1) if index.size else slice(0, 0)

    def pack(self, values: Mapping[str, object]) -> np.ndarray:
        """Flat float64 p from a mapping of every block name to an array of the block's shape."""
        missing = [name for name in self.blocks if name not in values]
        if missing:
            raise ValueError(f"missing parameter blocks: {missing}")
        unknown = [name for name in values if name not in self.blocks]
        if unknown:
            raise ValueError(f"unknown parameter blocks: {unknown}; have {list(self.blocks)}")
        p = np.empty(self.size)
        for name, block in self.blocks.items():
            value = np.asarray(values[name], dtype=float)
            if value.shape != block.shape:
                raise ValueError(
                    f"parameter block {name!r} must have shape {block.shape}, got {value.shape}"
                )
            p[self.slice(name)] = value.ravel()
        return p

    def unpack(self, p: Array) -> dict[str, Array]:
        """Named views ``(..., *block.shape)`` of a p batched on leading axes."""
        if p.shape[-1] != self.size:
            raise ValueError(f"p must have {self.size} entries on its last axis, got {p.shape[-1]}")
        return {name: take_last(p, index) for name, index in self._index.items()}


@dataclass(frozen=True)
class TrajectoryLayout:
    """Positions of states and controls in y = [x_0, u_0, x_1, u_1, ..., u_{H-1}, x_H]."""

    horizon: int
    n_x: int
    n_u: int

    def __post_init__(self) -> None:
        if self.horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {self.horizon}")

    @property
    def size(self) -> int:
        return (self.horizon + 1) * self.n_x + self.horizon * self.n_u

    @property
    def state_index(self) -> np.ndarray:
        """``(H + 1, n_x)`` indices of the states in y."""
        stride = self.n_x + self.n_u
        return np.arange(self.horizon + 1)[:, None] * stride + np.arange(self.n_x)[None, :]

    @property
    def control_index(self) -> np.ndarray:
        """``(H, n_u)`` indices of the controls in y."""
        stride = self.n_x + self.n_u
        return np.arange(self.horizon)[:, None] * stride + self.n_x + np.arange(self.n_u)[None, :]

    def split(self, y: Array) -> tuple[Array, Array]:
        """States ``(..., H + 1, n_x)`` and controls ``(..., H, n_u)`` of a batched y."""
        if y.shape[-1] != self.size:
            raise ValueError(f"y must have {self.size} entries on its last axis, got {y.shape[-1]}")
        return take_last(y, self.state_index), take_last(y, self.control_index)

    def join(self, states: Array, controls: Array, ops) -> Array:
        """Inverse of :meth:`split`: interleave states and controls into y."""
        steps = ops.concatenate([states[..., :-1, :], controls], axis=-1)
        return ops.concatenate([ops.flatten_trailing(steps, 2), states[..., -1, :]], axis=-1)
