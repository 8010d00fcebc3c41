"""Array namespaces: the small math vocabulary in which dynamics and constraints are written once.

Every model function in dcil_opt takes plain array *components* and an ``ops`` namespace and uses
only arithmetic operators, indexing with ``[..., i]`` / ``[..., None]`` and the methods below. The
same function then evaluates with

* :data:`NUMPY` on ``float`` arrays (simulator, metrics, reports),
* :data:`TORCH` on tensors batched on leading axes (training, correction), and
* :data:`CASADI` on NumPy *object* arrays whose elements are CasADi ``SX``/``MX`` scalars
  (IPOPT, QP linearisation). Object arrays give CasADi expressions NumPy's broadcasting, so the
  code path is identical to the numeric one.

Rule for model code: never reduce an array to a bare scalar with indexing (a bare CasADi scalar
combined with an object array silently turns into a CasADi matrix). Use ``x[..., i:i+1]`` or the
reductions here, which always return arrays.
"""

from __future__ import annotations

import importlib
import operator
import sys
from abc import ABC, abstractmethod
from typing import Any, Callable, Sequence

import casadi as ca
import numpy as np


class _LazyTorch:
    """torch, imported on first use: a direct solve (NumPy and CasADi only) never pays its
    ~2 s import. Each attribute is looked up once and then kept."""

    def __getattr__(self, name: str) -> Any:
        value = getattr(importlib.import_module("torch"), name)
        setattr(self, name, value)
        return value


torch = _LazyTorch()


def _is_tensor(x: Any) -> bool:
    """Whether ``x`` is a torch tensor, without importing torch (none exists before it is imported)."""
    return "torch" in sys.modules and sys.modules["torch"].is_tensor(x)

Array = Any
"""An ``np.ndarray`` (float or CasADi object dtype) or a ``torch.Tensor``."""

# sqrt(x^2 + EPS) keeps distances differentiable at 0 (a robot spawned on an obstacle centre);
# it reads 1e-8 m at zero distance and shifts a 1 m distance by 5e-17 m.
DISTANCE_EPS = 1e-16


class ArrayOps(ABC):
    """The math namespace one backend provides; see the module docstring."""

    name: str

    @abstractmethod
    def sin(self, x: Array) -> Array: ...

    @abstractmethod
    def cos(self, x: Array) -> Array: ...

    @abstractmethod
    def tan(self, x: Array) -> Array: ...

    @abstractmethod
    def atan(self, x: Array) -> Array: ...

    @abstractmethod
    def sqrt(self, x: Array) -> Array: ...

    @abstractmethod
    def maximum(self, a: Array, b: Array | float) -> Array: ...

    @abstractmethod
    def minimum(self, a: Array, b: Array | float) -> Array: ...

    @abstractmethod
    def where_nonnegative(self, condition: Array, a: Array | float, b: Array | float) -> Array:
        """``a`` where ``condition >= 0``, else ``b`` (elementwise, broadcasting)."""

    @abstractmethod
    def stack(self, arrays: Sequence[Array], axis: int = -1) -> Array: ...

    @abstractmethod
    def concatenate(self, arrays: Sequence[Array], axis: int = -1) -> Array: ...

    @abstractmethod
    def sum(self, x: Array, axis: int = -1, keepdims: bool = False) -> Array: ...

    @abstractmethod
    def cumsum(self, x: Array, axis: int = -1) -> Array:
        """Running sums along ``axis``, added in order (as a loop of additions would be)."""

    @abstractmethod
    def select_at_min(self, keys: Array, values: Sequence[Array]) -> tuple[Array, ...]:
        """Each array of ``values`` at the position of the smallest ``keys`` along the last axis
        (first on ties); the arrays broadcast against ``keys``."""

    @abstractmethod
    def flatten_trailing(self, x: Array, n_axes: int) -> Array:
        """Merge the last ``n_axes`` axes into one."""

    def stop_gradient(self, x: Array) -> Array:
        """``x``, for a quantity whose derivative is known to be zero where it is used (e.g. it
        only selects among branches): torch detaches it, so its graph is neither recorded nor
        differentiated; the symbolic and numeric backends keep the expression as it is."""
        return x

    def relu(self, x: Array) -> Array:
        return self.maximum(x, 0.0)

    def hypot(self, dx: Array, dy: Array) -> Array:
        """Euclidean norm of (dx, dy), smoothed at zero by :data:`DISTANCE_EPS`."""
        return self.sqrt(dx * dx + dy * dy + DISTANCE_EPS)

    def clip(self, x: Array, lower: float, upper: float) -> Array:
        return self.minimum(self.maximum(x, lower), upper)

    def per_element(self, function: Callable[..., Array], arrays: Sequence[Array], core_ndims: Sequence[int]) -> Array:
        """``function(*arrays, self)`` for a ``function`` that broadcasts over the arrays' leading
        axes, array i's last ``core_ndims[i]`` axes making up one element. Arrays evaluate it as
        it is; CasADi builds it once per element shape and calls that (see :class:`CasadiOps`)."""
        return function(*arrays, self)


class NumpyOps(ArrayOps):
    name = "numpy"

    def sin(self, x):
        return np.sin(x)

    def cos(self, x):
        return np.cos(x)

    def tan(self, x):
        return np.tan(x)

    def atan(self, x):
        return np.arctan(x)

    def sqrt(self, x):
        return np.sqrt(x)

    def maximum(self, a, b):
        return np.maximum(a, b)

    def minimum(self, a, b):
        return np.minimum(a, b)

    def where_nonnegative(self, condition, a, b):
        return np.where(condition >= 0, a, b)

    def stack(self, arrays, axis=-1):
        return np.stack(np.broadcast_arrays(*arrays), axis=axis)

    def concatenate(self, arrays, axis=-1):
        return np.concatenate(arrays, axis=axis)

    def sum(self, x, axis=-1, keepdims=False):
        return np.sum(x, axis=axis, keepdims=keepdims)

    def cumsum(self, x, axis=-1):
        return np.cumsum(x, axis=axis)

    def select_at_min(self, keys, values):
        index = np.argmin(keys, axis=-1)[..., None]
        return tuple(np.take_along_axis(np.broadcast_to(v, keys.shape), index, axis=-1)[..., 0] for v in values)

    def flatten_trailing(self, x, n_axes):
        return np.reshape(x, x.shape[: x.ndim - n_axes] + (-1,))


class TorchOps(ArrayOps):
    name = "torch"

    def sin(self, x):
        return torch.sin(x)

    def cos(self, x):
        return torch.cos(x)

    def tan(self, x):
        return torch.tan(x)

    def atan(self, x):
        return torch.atan(x)

    def sqrt(self, x):
        return torch.sqrt(x)

    def maximum(self, a, b):
        return torch.clamp(a, min=b) if not _is_tensor(b) else torch.maximum(a, b)

    def minimum(self, a, b):
        return torch.clamp(a, max=b) if not _is_tensor(b) else torch.minimum(a, b)

    def where_nonnegative(self, condition, a, b):
        return torch.where(condition >= 0, a, b)

    def stop_gradient(self, x):
        return x.detach() if _is_tensor(x) else x

    def stack(self, arrays, axis=-1):
        return torch.stack(torch.broadcast_tensors(*arrays), dim=axis)

    def concatenate(self, arrays, axis=-1):
        return torch.cat(list(arrays), dim=axis)

    def sum(self, x, axis=-1, keepdims=False):
        return torch.sum(x, dim=axis, keepdim=keepdims)

    def cumsum(self, x, axis=-1):
        return torch.cumsum(x, dim=axis)

    def select_at_min(self, keys, values):
        index = torch.argmin(keys, dim=-1, keepdim=True)
        return tuple(torch.gather(torch.as_tensor(v, dtype=keys.dtype, device=keys.device).expand_as(keys), -1, index)
                     .squeeze(-1) for v in values)

    def flatten_trailing(self, x, n_axes):
        return x.reshape(*x.shape[: x.dim() - n_axes], -1)


def _elementwise(function, n_inputs: int):
    """Lift a CasADi scalar function to object arrays, always returning an array."""
    lifted = np.frompyfunc(function, n_inputs, 1)

    def apply(*args):
        return as_object_array(lifted(*args))

    return apply


def as_object_array(value: Any) -> np.ndarray:
    """Wrap a CasADi scalar (or an object array) as an object ndarray, never a bare scalar."""
    if isinstance(value, np.ndarray):
        return value.astype(object, copy=False)
    wrapped = np.empty((), dtype=object)
    wrapped[()] = value
    return wrapped


class CasadiOps(ArrayOps):
    """CasADi SX or MX scalars held in NumPy object arrays."""

    name = "casadi"

    sin = staticmethod(_elementwise(ca.sin, 1))
    cos = staticmethod(_elementwise(ca.cos, 1))
    tan = staticmethod(_elementwise(ca.tan, 1))
    atan = staticmethod(_elementwise(ca.atan, 1))
    sqrt = staticmethod(_elementwise(ca.sqrt, 1))
    maximum = staticmethod(_elementwise(ca.fmax, 2))
    minimum = staticmethod(_elementwise(ca.fmin, 2))
    _less = staticmethod(_elementwise(operator.lt, 2))
    _equal = staticmethod(_elementwise(operator.eq, 2))
    _if_else = staticmethod(_elementwise(ca.if_else, 3))

    def where_nonnegative(self, condition, a, b):
        return self._if_else(self._less(condition, 0.0), b, a)

    def per_element(self, function, arrays, core_ndims):
        # Building a graph scalar by scalar costs a Python call per operation; a driving NLP's
        # lane distances are ~10^5 of them (seconds per structure and process). Built once on one
        # element's symbols, the SX function is then called per element, which expands the same
        # operations in C++.
        arrays = [as_object_array(a) for a in arrays]
        cores = [a.shape[a.ndim - n:] if n else () for a, n in zip(arrays, core_ndims)]
        batch = np.broadcast_shapes(*[a.shape[:a.ndim - n] for a, n in zip(arrays, core_ndims)])
        element, out_shape = _element_function(self, function, tuple(cores))
        flat = [np.broadcast_to(a, batch + core).reshape((-1, int(np.prod(core, dtype=int)))) for a, core in zip(arrays, cores)]
        results = np.empty((int(np.prod(batch, dtype=int)), int(np.prod(out_shape, dtype=int))), dtype=object)
        for i in range(results.shape[0]):
            value = element(*[ca.vertcat(*row) for row in (f[i] for f in flat)])
            results[i] = symbolic_to_array(value)
        return results.reshape(batch + out_shape)

    def stack(self, arrays, axis=-1):
        return np.stack(np.broadcast_arrays(*[as_object_array(a) for a in arrays]), axis=axis)

    def concatenate(self, arrays, axis=-1):
        return np.concatenate([as_object_array(a) for a in arrays], axis=axis)

    def sum(self, x, axis=-1, keepdims=False):
        return as_object_array(np.sum(x, axis=axis, keepdims=keepdims))

    def cumsum(self, x, axis=-1):
        return as_object_array(np.cumsum(as_object_array(x), axis=axis))

    def select_at_min(self, keys, values):
        keys = as_object_array(keys)
        best_key, best_index = keys[..., 0], np.zeros(keys.shape[:-1], dtype=object)
        # Strict "<" keeps the first minimum, like numpy/torch argmin.
        for j in range(1, keys.shape[-1]):
            better = self._less(keys[..., j], best_key)
            best_key = self._if_else(better, keys[..., j], best_key)
            best_index = self._if_else(better, float(j), best_index)
        # Each value as a sum of one-hot terms (exact: the other terms are zeros), one comparison
        # per position shared by all values; chained if_else per value cost twice the instructions.
        chosen = [self._equal(best_index, float(j)) for j in range(keys.shape[-1])]
        selected = []
        for value in values:
            value = np.broadcast_to(as_object_array(value), keys.shape)
            terms = [self._if_else(chosen[j], value[..., j], 0.0) for j in range(keys.shape[-1])]
            selected.append(as_object_array(sum(terms[1:], terms[0])))
        return tuple(selected)

    def flatten_trailing(self, x, n_axes):
        return np.reshape(x, x.shape[: x.ndim - n_axes] + (-1,))


NUMPY = NumpyOps()
TORCH = TorchOps()
CASADI = CasadiOps()


def symbolic_to_array(symbol: ca.SX | ca.MX) -> np.ndarray:
    """A CasADi column vector as a 1-D object array of its scalar elements."""
    elements = np.empty(symbol.numel(), dtype=object)
    for i in range(symbol.numel()):
        elements[i] = symbol[i]
    return elements


_ELEMENT_FUNCTIONS: dict[tuple[Any, ...], tuple[ca.Function, tuple[int, ...]]] = {}


def _element_function(ops: "CasadiOps", function: Callable[..., Array],
                      cores: tuple[tuple[int, ...], ...]) -> tuple[ca.Function, tuple[int, ...]]:
    """``function`` on SX symbols of one element per core shape, as a CasADi Function, and the
    shape of its output (built once per ops, function and shapes)."""
    key = (ops, function, cores)
    if key not in _ELEMENT_FUNCTIONS:
        symbols = [ca.SX.sym(f"a{i}", int(np.prod(core, dtype=int))) for i, core in enumerate(cores)]
        # A leading axis of one: NumPy turns 0-d object arrays into bare scalars, which the
        # element-wise CasADi operations do not take.
        inputs = [symbolic_to_array(symbol).reshape((1,) + core) for symbol, core in zip(symbols, cores)]
        output = as_object_array(function(*inputs, ops))
        _ELEMENT_FUNCTIONS[key] = (ca.Function("element_" + function.__name__.strip("_"), symbols,
                                               [array_to_symbolic(output)]), output.shape[1:])
    return _ELEMENT_FUNCTIONS[key]


def array_to_symbolic(array: np.ndarray, kind: type = ca.SX) -> ca.SX | ca.MX:
    """A (flattened) object array of CasADi scalars as a column vector of ``kind``."""
    flat = as_object_array(array).ravel()
    if flat.size == 0:
        return kind(0, 1)
    return ca.vertcat(*flat)


def take_last(array: Array, index: np.ndarray) -> Array:
    """``array[..., index]`` for an integer index array of any shape, for every backend."""
    if _is_tensor(array):
        return array[..., torch.from_numpy(index).to(array.device)]
    return array[..., index]


def ops_for(x: Array) -> ArrayOps:
    """The namespace that evaluates ``x``."""
    if _is_tensor(x):
        return TORCH
    if isinstance(x, np.ndarray) and x.dtype == object:
        return CASADI
    return NUMPY
