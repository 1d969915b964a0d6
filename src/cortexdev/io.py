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
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import importlib
import json
import math
import os
import secrets

import numpy as np
import safetensors
import safetensors.numpy

__all__ = ["FORMAT_VERSION", "load", "register", "save"]

FORMAT = "cortexdev"
FORMAT_VERSION = 1
_SUPPORTED_VERSIONS = (1,)
_CHECKED_KEYS = ("format", "format_version", "class", "params", "state")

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

    The file is written to a temporary file in the same directory and then
    moved over ``path`` with ``os.replace``: a save that fails leaves an
    existing file at ``path`` untouched. See the module docstring for the
    layout.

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
    _write_atomic(os.fsdecode(os.fspath(path)), safetensors.numpy.save(tensors, metadata))


def load(path):
    """Re-create a learner saved by :func:`save`; nothing is unpickled.

    Only classes recorded by :func:`register` are instantiated. A recorded
    class whose name starts with ``cortexdev.`` and that is not registered
    yet has its module imported first, which registers it.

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
        unsupported format version, or names a class that is not registered.
        The message names the file.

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
        node = {
            "class": metadata["class"],
            "params": json.loads(metadata["params"]),
            "state": json.loads(metadata["state"]),
        }
        return _Decoder(tensors).learner(node)
    except (KeyError, IndexError, TypeError, ValueError, AttributeError) as error:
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


def _write_atomic(path: str, data: bytes) -> None:
    directory, name = os.path.split(path)
    temporary = os.path.join(directory, f".{name}.{secrets.token_hex(8)}.tmp")
    # os.open with mode 0o666 lets the umask decide the permissions, as open() would.
    descriptor = os.open(temporary, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_BINARY", 0), 0o666)
    try:
        with os.fdopen(descriptor, "wb") as file:
            file.write(data)
            file.flush()
            os.fsync(file.fileno())
        os.replace(temporary, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(temporary)
        raise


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
    """Inverse of :class:`_Encoder`; raises KeyError/TypeError/ValueError on a malformed node."""

    def __init__(self, tensors: dict[str, np.ndarray]):
        self.tensors = tensors

    def learner(self, node: dict):
        cls = _resolve(node["class"], "learner")
        # A parameter added after a file was written takes the value the model then had, not today's default.
        params = {**getattr(cls, "_params_before_saved", {}),
                  **{key: self.value(item) for key, item in node["params"].items()}}
        model = cls(**params)
        for key, item in node["state"].items():
            value = self.value(item)
            if not _is_state(key, value):
                raise ValueError(f"{key!r} is not a state attribute name")
            setattr(model, key, value)
        return model

    def value(self, node):
        if node is None or type(node) in (bool, int, float, str):
            return node
        if type(node) is list:
            return [self.value(item) for item in node]
        kind = node["$type"]
        if kind == "tuple":
            return tuple(self.value(item) for item in node["items"])
        if kind == "dict":
            return {self.value(key): self.value(item) for key, item in node["items"]}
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
            array = np.empty(len(items), dtype=object)
            for i, item in enumerate(items):
                array[i] = self.value(item)
            return array.reshape(node["shape"])
        if kind == "generator":
            state = self.value(node["state"])
            bit_generator = _BIT_GENERATORS[state["bit_generator"]]()
            bit_generator.state = state
            return np.random.Generator(bit_generator)
        if kind == "dataclass":
            cls = _resolve(node["class"], "dataclass")
            return cls(**{key: self.value(item) for key, item in node["fields"].items()})
        if kind == "learner":
            return self.learner(node)
        raise ValueError(f"unknown value type {kind!r}")

    def _array(self, node: dict) -> np.ndarray:
        tensor = self.tensors[node["tensor"]]
        dtype, shape = np.dtype(node["dtype"]), tuple(node["shape"])
        if dtype.kind not in _ARRAY_KINDS:
            raise ValueError(f"tensor {node['tensor']!r}: unsupported dtype {dtype}")
        if dtype in _NATIVE_DTYPES:
            if tensor.dtype != dtype or tensor.shape != shape:
                raise ValueError(f"tensor {node['tensor']!r} is {tensor.dtype}{tensor.shape}, expected {dtype}{shape}")
            return tensor
        if tensor.dtype != np.uint8 or tensor.shape != (math.prod(shape) * dtype.itemsize,):
            raise ValueError(f"tensor {node['tensor']!r} does not hold the bytes of a {dtype}{shape} array")
        return tensor.view(dtype).reshape(shape)


def _resolve(name: str, kind: str) -> type:
    """The registered class ``name``, importing its cortexdev module if needed."""
    if name not in _REGISTRY and name.startswith("cortexdev."):
        _import_owner(name)
    cls = _REGISTRY.get(name)
    if cls is None:
        raise ValueError(f"class {name!r} is not registered with cortexdev.io.register")
    if kind == "dataclass" and not dataclasses.is_dataclass(cls):
        raise ValueError(f"class {name!r} is registered but is not a dataclass")
    if kind == "learner" and not callable(getattr(cls, "get_params", None)):
        raise ValueError(f"class {name!r} is registered but is not a learner (no get_params)")
    return cls


def _import_owner(name: str) -> None:
    """Import the longest importable ``cortexdev.`` module prefix of a class name."""
    parts = name.split(".")
    for stop in range(len(parts) - 1, 0, -1):
        module = ".".join(parts[:stop])
        if not all(part.isidentifier() for part in parts[:stop]):
            continue
        try:
            importlib.import_module(module)
            return
        except ModuleNotFoundError as error:
            if not (error.name and (module == error.name or module.startswith(error.name + "."))):
                raise
