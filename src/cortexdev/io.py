"""Save and load cortexdev learners, without pickle.

A model file is one safetensors file. Its tensors are the model's arrays; its
metadata (string values only) holds

================== ===========================================================
``format``         ``"cortexdev"``
``format_version`` ``"1"``
``class``          registered name of the model's class, ``module.qualname``
``params``         JSON object: ``model.get_params(deep=False)``, encoded
``state``          JSON object: the learned state, encoded, arrays referenced
                   by tensor name
``checksum``       hex SHA-256 over the five entries above and every tensor
                   (name, dtype, shape, bytes) in sorted name order
================== ===========================================================

The learned state is every public instance attribute whose name ends in
``_``, plus every private attribute holding a ``numpy.random.Generator`` (its
``bit_generator.state`` is saved, so a loaded model draws the same numbers).

JSON encoding of a value: ``None``, ``bool``, ``int``, ``str`` and finite
``float`` are themselves; a ``list`` is a JSON array; every other value is an
object tagged by ``"$type"``:

================ ==============================================================
``tuple``        ``items``: list of encoded values
``dict``         ``items``: list of ``[key, value]`` pairs, both encoded
``float``        ``value``: ``"inf"``, ``"-inf"`` or ``"nan"``
``array``        ``tensor``, ``dtype`` (numpy ``dtype.str``), ``shape``
``numpy_scalar`` as ``array``, with shape ``[]``; loads as the numpy scalar
``object_array`` ``shape``, ``items``: encoded elements in C order
``generator``    ``state``: encoded ``bit_generator.state``
``dataclass``    ``class``, ``fields``: object of encoded ``__init__`` fields
``learner``      ``class``, ``params``, ``state``, as at the top level
================ ==============================================================

A tensor is named by the path of its value: ``bottom_up_`` at the top level,
``layers_.0.bottom_up_`` inside a list of learners, ``params.init`` for a
parameter, ``table_.cat`` for the value of key ``"cat"`` of a dict and
``table_.#2`` for the third item of a dict whose key is not a str. A save
whose paths collide (keys containing dots, say) raises TypeError.

Little-endian arrays of bool, int8-64, uint8-64 and float16/32/64 are stored
as themselves; other numeric (complex, big-endian, ...), string and datetime
arrays as their raw bytes (a 1-d uint8 tensor), rebuilt from the recorded
dtype. Object arrays are encoded element by element in the JSON.

Not kept: object identity (a value referenced twice loads as two copies),
private attributes other than generators, a generator's seed sequence
(``spawn`` after loading differs).

What a file can and cannot do
-----------------------------
The checksum detects corruption, not tampering: it is unkeyed, and anyone who
edits a file can recompute it. So :func:`load` validates what it reads:

- every JSON entry is nested at most ``MAX_NESTING`` levels deep, and every
  declared size (an array's shape) is at most the file's length in bytes, both
  checked before anything is built from them;
- classes come from the registry of :func:`register`-ed classes only; a name
  it lacks makes load import the one module of ``LEARNER_MODULES`` (a fixed
  list, the modules that define cortexdev's saved learners) that owns it, and
  no other module, whatever the file names;
- a learner class may define ``_check_state(self)``, which raises ValueError
  or TypeError unless the learned state fits the parameters and the arrays fit
  each other (shapes, dtypes, index ranges, finiteness). Load calls it on each
  learner, nested ones first, with the parameters and state set and before
  ``cls(**params)`` runs, so that a forged size never reaches an allocation.

Any failure is a ValueError naming the file and, for a state that does not
fit, the learner, the array, what was expected and what came.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import importlib
import json
import math
import os
import re

import numpy as np
import safetensors
import safetensors.numpy

from cortexdev._files import write_atomic

__all__ = [
    "FORMAT_VERSION", "LEARNER_MODULES", "MAX_NESTING", "load",
    "register", "save",
]

FORMAT = "cortexdev"
FORMAT_VERSION = 1
_SUPPORTED_VERSIONS = (1,)
_CHECKED_KEYS = ("format", "format_version", "class", "params", "state")

MAX_NESTING = 64
"""Deepest nesting of JSON arrays and objects that :func:`load` reads (a saved navigation agent reaches 13)."""
LEARNER_MODULES = (
    "cortexdev.decomposition",
    "cortexdev.layers",
    "cortexdev.motivation",
    "cortexdev.navigation.agent",
    "cortexdev.pathway.filters",
    "cortexdev.pathway.network",
    "cortexdev.pathway.pooled",
    "cortexdev.pathway.sparse",
    "cortexdev.plasticity",
    "cortexdev.tree.estimators",
    "cortexdev.tree.node",
    "cortexdev.tree.statistics",
    "cortexdev.tree.tree",
    "cortexdev.wwn.network",
)
"""The modules whose import registers cortexdev's saved classes: the only ones :func:`load` imports."""
_JSON_STRING = re.compile(r'"[^"\\]*(?:\\.[^"\\]*)*"')
_JSON_BRACKETS = re.compile(r"[\[\]{}]")

_REGISTRY: dict[str, type] = {}

_NATIVE_DTYPES = frozenset(
    np.dtype(name).newbyteorder("<")  # safetensors is little-endian
    for name in (
        "bool", "int8", "int16", "int32", "int64",
        "uint8", "uint16", "uint32", "uint64",
        "float16", "float32", "float64",
    )
)
# bool, signed, unsigned, float, complex, bytes, str, timedelta, datetime.
_ARRAY_KINDS = "biufcSUmM"
_BIT_GENERATORS = {
    cls.__name__: cls
    for cls in (np.random.PCG64, np.random.PCG64DXSM, np.random.MT19937, np.random.Philox, np.random.SFC64)
}


def register(cls: type) -> type:
    """Record a learner or dataclass so that :func:`load` may re-create it.

    The class is recorded under ``f"{cls.__module__}.{cls.__qualname__}"``;
    registering another class under the same name replaces the first.

    Parameters
    ----------
    cls : type
        A learner (has ``get_params(deep=False)`` and is re-created with
        ``cls(**params)``) or a dataclass (re-created from its ``__init__``
        fields). A learner may name, in a class attribute
        ``_params_before_saved``, the values of parameters added after files
        were written with it: such a file lacks them and loads with those
        values, so an old model keeps behaving as it did.

    Returns
    -------
    cls : type
        Unchanged, so that ``register`` works as a class decorator.

    Examples
    --------
    >>> from dataclasses import dataclass
    >>> @register
    ... @dataclass(frozen=True)
    ... class Window:
    ...     rows: int = 20
    ...     cols: int = 20
    >>> Window().rows
    20
    """
    _REGISTRY[_class_name(cls)] = cls
    return cls


def save(model, path) -> None:
    """Write a registered learner, hyperparameters and learned state, to one file.

    The file is written to a temporary file in the same directory, flushed to
    disk, and moved over ``path`` with ``os.replace``; then the directory is
    flushed, so the new name survives a crash. A save that fails leaves an
    existing file at ``path`` untouched and removes its temporary file; one
    killed outright leaves it behind (``.NAME.PID.HEX.tmp``), and the next
    save to the same path removes every such file whose process has ended.
    A file that is overwritten keeps its permissions (a new one gets those of
    the umask), and a ``path`` that is a symbolic link is written through: the
    file it points at is replaced, the link stays. See the module docstring
    for the layout.

    Parameters
    ----------
    model : learner
        An instance of a class decorated with :func:`register`.
    path : str or os.PathLike
        Destination file; its directory must exist.

    Raises
    ------
    TypeError
        If the model, a parameter or a state attribute (or anything inside
        them) has a type that cannot be saved, or is a learner or dataclass
        whose class is not registered. The message names the attribute.

    Examples
    --------
    >>> import os, tempfile
    >>> import numpy as np
    >>> from sklearn.base import BaseEstimator
    >>> @register
    ... class RunningMean(BaseEstimator):
    ...     def __init__(self, decay=0.5):
    ...         self.decay = decay
    ...     def partial_fit(self, x):
    ...         self.mean_ = getattr(self, "mean_", 0.0) * self.decay + (1 - self.decay) * np.asarray(x)
    ...         return self
    >>> model = RunningMean(decay=0.25).partial_fit([2.0, 4.0])
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     save(model, os.path.join(folder, "mean.safetensors"))
    ...     again = load(os.path.join(folder, "mean.safetensors"))
    >>> again.decay, again.mean_
    (0.25, array([1.5, 3. ]))
    """
    tensors: dict[str, np.ndarray] = {}
    entry = _Encoder(tensors).learner(model, "")
    metadata = {
        "format": FORMAT,
        "format_version": str(FORMAT_VERSION),
        "class": entry["class"],
        "params": json.dumps(entry["params"], allow_nan=False),
        "state": json.dumps(entry["state"], allow_nan=False),
    }
    metadata["checksum"] = _checksum(metadata, tensors)
    write_atomic(os.fsdecode(os.fspath(path)), safetensors.numpy.save(tensors, metadata))


def load(path):
    """Re-create a learner saved by :func:`save`; nothing is unpickled.

    Only classes recorded by :func:`register` are instantiated. A class that
    is not registered yet and whose module is one of ``LEARNER_MODULES`` has
    that module imported first, which registers it; no other module is ever
    imported. Each learner's state is checked by its ``_check_state`` before
    the learner is built (see the module docstring).

    Parameters
    ----------
    path : str or os.PathLike
        File written by :func:`save`.

    Returns
    -------
    model : learner
        ``cls(**params)`` with the learned state set; its random generators
        continue where the saved model's stopped.

    Raises
    ------
    FileNotFoundError
        If there is no file at ``path``.
    ValueError
        If the file is not a safetensors file, is truncated or corrupted
        (checksum mismatch), is not a cortexdev model, was written by an
        unsupported format version, names a class that is not registered, is
        nested deeper than ``MAX_NESTING``, declares a size larger than the
        file, or holds a state that does not fit its learner. The message
        names the file.

    Examples
    --------
    >>> from cortexdev.plasticity import AmnesicMeanCovariance
    >>> import os, tempfile
    >>> accumulator = AmnesicMeanCovariance(2).update([[0.0, 0.0], [2.0, 4.0]])
    >>> with tempfile.TemporaryDirectory() as folder:
    ...     save(accumulator, os.path.join(folder, "acc.safetensors"))
    ...     again = load(os.path.join(folder, "acc.safetensors"))
    >>> again.mean_, again.n_samples_seen_
    (array([1., 2.]), 2)
    """
    path = os.fsdecode(os.fspath(path))
    try:
        with safetensors.safe_open(path, framework="numpy") as handle:
            metadata = _checked_header(handle.metadata(), path)
            tensors = {name: handle.get_tensor(name) for name in handle.keys()}
    # get_tensor raises TypeError or AttributeError for dtypes numpy lacks (bfloat16, float8).
    except (safetensors.SafetensorError, TypeError, AttributeError) as error:
        raise ValueError(f"cannot load '{path}': not a valid safetensors file ({error})") from error
    if _checksum(metadata, tensors) != metadata["checksum"]:
        raise ValueError(f"cannot load '{path}': checksum mismatch, the file is corrupted")
    try:
        for key in ("params", "state"):
            _check_nesting(metadata[key], key)
        node = {
            "class": metadata["class"],
            "params": json.loads(metadata["params"]),
            "state": json.loads(metadata["state"]),
        }
        return _Decoder(tensors, os.path.getsize(path)).learner(node, "")
    # OverflowError: an integer too large for its place (a generator's state, a dtype); MemoryError: a
    # constructor that allocates from a parameter its class does not bound (the sizes load checks cannot).
    except (KeyError, IndexError, TypeError, ValueError, AttributeError, OverflowError, MemoryError) as error:
        raise ValueError(f"cannot load '{path}': {error}") from error


def _checked_header(metadata: dict[str, str] | None, path: str) -> dict[str, str]:
    """The metadata of a cortexdev file of a supported version, or ValueError."""
    if not metadata or metadata.get("format") != FORMAT:
        raise ValueError(f"cannot load '{path}': not a cortexdev model file (no format={FORMAT!r} metadata)")
    version = metadata.get("format_version", "")
    supported = ", ".join(map(str, _SUPPORTED_VERSIONS))
    if not version.isdecimal():
        raise ValueError(f"cannot load '{path}': malformed format_version {version!r}")
    if int(version) not in _SUPPORTED_VERSIONS:
        raise ValueError(
            f"cannot load '{path}': format version {version} is not supported; "
            f"this cortexdev reads format version(s) {supported}"
        )
    missing = [key for key in (*_CHECKED_KEYS, "checksum") if key not in metadata]
    if missing:
        raise ValueError(f"cannot load '{path}': metadata lacks {', '.join(missing)}")
    return metadata


def _check_nesting(text: str, key: str) -> None:
    """ValueError if the JSON ``text`` nests arrays and objects deeper than ``MAX_NESTING`` (before parsing it)."""
    depth = 0
    for bracket in _JSON_BRACKETS.findall(_JSON_STRING.sub("", text)):
        depth += 1 if bracket in "[{" else -1
        if depth > MAX_NESTING:
            raise ValueError(f"the {key} metadata is nested more than {MAX_NESTING} levels deep")


def _checksum(metadata: dict[str, str], tensors: dict[str, np.ndarray]) -> str:
    # Each item is framed as a JSON array, so no two different files hash the same byte stream.
    digest = hashlib.sha256()
    for key in _CHECKED_KEYS:
        digest.update(json.dumps([key, metadata[key]]).encode())
    for name in sorted(tensors):
        array = np.asarray(tensors[name], order="C")
        digest.update(json.dumps([name, array.dtype.str, list(array.shape)]).encode())
        digest.update(array)
    return digest.hexdigest()


def _class_name(cls: type) -> str:
    return f"{cls.__module__}.{cls.__qualname__}"


def _is_learner(value) -> bool:
    return not isinstance(value, type) and callable(getattr(value, "get_params", None))


def _is_state(name: str, value) -> bool:
    if name.startswith("_"):
        return isinstance(value, np.random.Generator)
    return name.endswith("_")


def _join(prefix: str, name) -> str:
    return f"{prefix}.{name}" if prefix else str(name)


class _Encoder:
    """Turns values into JSON-able nodes, putting arrays into ``tensors`` under their path."""

    def __init__(self, tensors: dict[str, np.ndarray]):
        self.tensors = tensors
        self.active: set[int] = set()  # containers being encoded, to catch cycles

    def learner(self, model, path: str) -> dict:
        if not _is_learner(model):
            kind = type(model).__qualname__
            raise TypeError(f"cannot save {path or 'model'}: {kind} is not a learner (no get_params)")
        with self._entered(model, path):
            params = model.get_params(deep=False)
            return {
                "$type": "learner",
                "class": self._registered_name(model, path),
                "params": {key: self.value(item, _join(path, f"params.{key}")) for key, item in params.items()},
                "state": {
                    key: self.value(item, _join(path, key))
                    for key, item in vars(model).items()
                    if _is_state(key, item)
                },
            }

    def value(self, value, path: str):
        if type(value) is np.ndarray:
            return self._object_array(value, path) if value.dtype == object else self._array(value, path)
        if isinstance(value, np.generic):
            return {**self._array(np.asarray(value), path), "$type": "numpy_scalar"}
        if value is None or type(value) in (bool, int, str):
            return value
        if type(value) is float:
            return value if math.isfinite(value) else {"$type": "float", "value": repr(value)}
        if type(value) in (list, tuple, dict):
            with self._entered(value, path):
                if type(value) is list:
                    return [self.value(item, _join(path, i)) for i, item in enumerate(value)]
                if type(value) is tuple:
                    items = [self.value(item, _join(path, i)) for i, item in enumerate(value)]
                    return {"$type": "tuple", "items": items}
                items = []
                for i, (key, item) in enumerate(value.items()):
                    where = _join(path, key if type(key) is str else f"#{i}")
                    items.append([self.value(key, f"{where}.key"), self.value(item, where)])
                return {"$type": "dict", "items": items}
        if isinstance(value, np.random.Generator):
            if type(value.bit_generator) not in _BIT_GENERATORS.values():
                kind = type(value.bit_generator).__qualname__
                raise TypeError(f"cannot save {path}: unsupported bit generator {kind}")
            return {"$type": "generator", "state": self.value(value.bit_generator.state, _join(path, "state"))}
        if dataclasses.is_dataclass(value) and not isinstance(value, type):
            with self._entered(value, path):
                fields = {f.name: getattr(value, f.name) for f in dataclasses.fields(value) if f.init}
                return {
                    "$type": "dataclass",
                    "class": self._registered_name(value, path),
                    "fields": {key: self.value(item, _join(path, key)) for key, item in fields.items()},
                }
        if _is_learner(value):
            return self.learner(value, path)
        raise TypeError(f"cannot save {path}: unsupported type {type(value).__module__}.{type(value).__qualname__}")

    def _array(self, array: np.ndarray, path: str) -> dict:
        if array.dtype.kind not in _ARRAY_KINDS:
            raise TypeError(f"cannot save {path}: unsupported array dtype {array.dtype}")
        if array.dtype in _NATIVE_DTYPES:
            stored = np.asarray(array, order="C")
        else:
            stored = np.frombuffer(array.tobytes(), dtype=np.uint8)
        if path in self.tensors:
            raise TypeError(f"cannot save {path}: another value already uses this tensor name")
        self.tensors[path] = stored
        return {"$type": "array", "tensor": path, "dtype": array.dtype.str, "shape": list(array.shape)}

    def _object_array(self, array: np.ndarray, path: str) -> dict:
        with self._entered(array, path):
            items = [self.value(item, _join(path, i)) for i, item in enumerate(array.ravel())]
        return {"$type": "object_array", "shape": list(array.shape), "items": items}

    @staticmethod
    def _registered_name(value, path: str) -> str:
        name = _class_name(type(value))
        if _REGISTRY.get(name) is not type(value):
            raise TypeError(f"cannot save {path or 'model'}: class {name} is not registered with cortexdev.io.register")
        return name

    @contextlib.contextmanager
    def _entered(self, container, path: str):
        if id(container) in self.active:
            raise TypeError(f"cannot save {path or 'model'}: it contains itself (circular reference)")
        self.active.add(id(container))
        try:
            yield
        finally:
            self.active.discard(id(container))


class _Decoder:
    """Inverse of :class:`_Encoder`; raises KeyError/TypeError/ValueError on a malformed node.

    ``limit`` is the file's length in bytes: no declared size may exceed it.
    """

    def __init__(self, tensors: dict[str, np.ndarray], limit: int):
        self.tensors = tensors
        self.limit = limit

    def learner(self, node: dict, path: str):
        cls = _resolve(node["class"], "learner")
        # A parameter added after a file was written takes the value the model then had, not today's default.
        params = {**getattr(cls, "_params_before_saved", {}),
                  **{key: self.value(item, _join(path, f"params.{key}")) for key, item in node["params"].items()}}
        state = {}
        for key, item in node["state"].items():
            value = self.value(item, _join(path, key))
            if not _is_state(key, value):
                raise ValueError(f"{key!r} is not a state attribute name")
            state[key] = value
        check = getattr(cls, "_check_state", None)
        if check is not None:
            # Checked as the learner will be, but before its constructor can allocate from a forged parameter.
            unbuilt = cls.__new__(cls)
            vars(unbuilt).update(params)
            vars(unbuilt).update(state)
            try:
                check(unbuilt)
            except (TypeError, ValueError) as error:
                raise ValueError(f"{path or 'the model'} ({cls.__qualname__}) does not hold a valid state: {error}") from error
        model = cls(**params)
        for key, value in state.items():
            setattr(model, key, value)
        return model

    def value(self, node, path: str):
        if node is None or type(node) in (bool, int, float, str):
            return node
        if type(node) is list:
            return [self.value(item, _join(path, i)) for i, item in enumerate(node)]
        kind = node["$type"]
        if kind == "tuple":
            return tuple(self.value(item, _join(path, i)) for i, item in enumerate(node["items"]))
        if kind == "dict":
            items = {}
            for i, (key, item) in enumerate(node["items"]):
                key = self.value(key, f"{path}.#{i}.key")
                items[key] = self.value(item, _join(path, key if type(key) is str else f"#{i}"))
            return items
        if kind == "float":
            if node["value"] not in ("inf", "-inf", "nan"):
                raise ValueError(f"bad non-finite float {node['value']!r}")
            return float(node["value"])
        if kind == "array":
            return self._array(node)
        if kind == "numpy_scalar":
            return self._array(node)[()]
        if kind == "object_array":
            items = node["items"]
            shape = self._shape(node, path)
            array = np.empty(len(items), dtype=object)
            for i, item in enumerate(items):
                array[i] = self.value(item, _join(path, i))
            return array.reshape(shape)
        if kind == "generator":
            state = self.value(node["state"], _join(path, "state"))
            bit_generator = _BIT_GENERATORS[state["bit_generator"]]()
            bit_generator.state = state
            return np.random.Generator(bit_generator)
        if kind == "dataclass":
            cls = _resolve(node["class"], "dataclass")
            return cls(**{key: self.value(item, _join(path, key)) for key, item in node["fields"].items()})
        if kind == "learner":
            return self.learner(node, path)
        raise ValueError(f"unknown value type {kind!r}")

    def _shape(self, node: dict, where: str) -> tuple[int, ...]:
        """The declared shape of an array node: integers from 0 to the file's length in bytes."""
        shape = node["shape"]
        if type(shape) is not list or any(type(size) is not int or not 0 <= size <= self.limit for size in shape):
            raise ValueError(f"{where}: shape {shape!r} is not a list of sizes from 0 to the file's {self.limit} bytes")
        return tuple(shape)

    def _array(self, node: dict) -> np.ndarray:
        tensor = self.tensors[node["tensor"]]
        shape = self._shape(node, f"tensor {node['tensor']!r}")
        dtype = np.dtype(node["dtype"])
        if dtype.kind not in _ARRAY_KINDS:
            raise ValueError(f"tensor {node['tensor']!r}: unsupported dtype {dtype}")
        if dtype in _NATIVE_DTYPES:
            if tensor.dtype != dtype or tensor.shape != shape:
                raise ValueError(f"tensor {node['tensor']!r} is {tensor.dtype}{tensor.shape}, expected {dtype}{shape}")
            return tensor
        if tensor.dtype != np.uint8 or tensor.shape != (math.prod(shape) * dtype.itemsize,):
            raise ValueError(f"tensor {node['tensor']!r} does not hold the bytes of a {dtype}{shape} array")
        return tensor.view(dtype).reshape(shape)


def _resolve(name, kind: str) -> type:
    """The registered class ``name``, importing its module first if that is one of ``LEARNER_MODULES``."""
    if type(name) is not str:
        raise ValueError(f"a class name must be a string, got {name!r}")
    if name not in _REGISTRY:
        owners = [module for module in LEARNER_MODULES if name.startswith(module + ".")]
        if owners:
            importlib.import_module(max(owners, key=len))
    cls = _REGISTRY.get(name)
    if cls is None:
        raise ValueError(f"class {name!r} is not registered with cortexdev.io.register")
    if kind == "dataclass" and not dataclasses.is_dataclass(cls):
        raise ValueError(f"class {name!r} is registered but is not a dataclass")
    if kind == "learner" and not callable(getattr(cls, "get_params", None)):
        raise ValueError(f"class {name!r} is registered but is not a learner (no get_params)")
    return cls
