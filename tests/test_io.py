"""Tests of cortexdev.io: round trips of every kind of state, and every way a file can be bad."""

import collections
import doctest
import json
import math
import os
import pickle

import numpy as np
import pytest
import safetensors
import safetensors.numpy
from sklearn.base import BaseEstimator

import cortexdev.io
from cortexdev.io import load, register, save
from cortexdev.plasticity import AmnesicSchedule


@register
class Layer(BaseEstimator):
    """A tiny learner with an owned generator of any bit-generator kind."""

    def __init__(self, n_neurons=3, schedule=AmnesicSchedule(), bit_generator="PCG64", random_state=None):
        self.n_neurons = n_neurons
        self.schedule = schedule
        self.bit_generator = bit_generator
        self.random_state = random_state

    def partial_fit(self, X):
        if not hasattr(self, "weights_"):
            self._rng = np.random.Generator(getattr(np.random, self.bit_generator)(self.random_state))
            self.weights_ = self._rng.standard_normal((self.n_neurons, X.shape[1])).astype(np.float32)
            self.ages_ = np.zeros(self.n_neurons, dtype=np.int64)
        winner = int(self._rng.integers(self.n_neurons, dtype=np.int32))  # leaves a buffered uint32 behind
        self.weights_[winner] += 0.5 * (X.mean(axis=0) - self.weights_[winner])
        self.ages_[winner] += 1
        return self


@register
class Network(BaseEstimator):
    """A learner holding every kind of state the format supports."""

    def __init__(self, sizes=(3, 2), alpha=0.5, name="net", tags=None, schedule=None, top_k=None, random_state=0):
        self.sizes = sizes
        self.alpha = alpha
        self.name = name
        self.tags = tags
        self.schedule = schedule
        self.top_k = top_k
        self.random_state = random_state

    def fit(self, X):
        self._rng = np.random.default_rng(self.random_state)
        self._cache = object()  # private and not a generator: not state
        self.weights_ = self._rng.standard_normal((2, 3))
        self.bias_ = np.arange(3, dtype=np.float32)
        self.counts_ = np.array([[1, -2], [3, 2**40]], dtype=np.int64)
        self.mask_ = np.array([True, False, True])
        self.energy_ = np.array(1.5)
        self.done_ = np.array(True)
        self.step_ = np.array(7, dtype=np.int64)
        self.empty_ = np.zeros((0, 3), dtype=np.float32)
        self.strided_ = np.asfortranarray(self._rng.random((3, 4)))[:, ::2]
        self.big_endian_ = np.arange(4, dtype=">f8")
        self.small_ = np.array([1, 255], dtype=np.uint8), np.array([0.5, -1], dtype=np.float16)
        self.spectrum_ = np.array([1 + 2j, -3.5j], dtype=np.complex128)
        self.classes_ = np.array(["cat", "dog"])
        self.feature_names_in_ = np.array(["x0", "x1", "x2"], dtype=object)
        self.n_samples_seen_ = len(X)
        self.loss_ = 0.1
        self.best_ = float("inf")
        self.nan_ = float("nan")
        self.rate_ = np.float32(0.25)
        self.index_ = np.int64(-3)
        self.flag_ = np.bool_(False)
        self.status_ = "fitted"
        self.unused_ = None
        self.history_ = [1, 2.5, "x", None, [True, -0.0], np.arange(2)]
        self.label_index_ = {"cat": 0, 1: "one", (1, 2): [3]}
        self.layer_ = Layer(bit_generator="MT19937", random_state=1).partial_fit(X)
        self.layers_ = [Layer(n_neurons=2, random_state=s).partial_fit(X) for s in (2, 3)]
        self._rng.integers(10, dtype=np.int32)
        return self


def make_network():
    X = np.random.default_rng(9).random((4, 3))
    return Network(tags=["a", "b"], schedule=AmnesicSchedule(t1=20, t2=200, c=2.0, r=float("inf")), top_k=(1,)).fit(X)


def state_of(model):
    return {name: value for name, value in vars(model).items() if cortexdev.io._is_state(name, value)}


def assert_same(a, b, where="model"):
    """Equal values of exactly the same types, recursively; NaN equals NaN."""
    assert type(a) is type(b), f"{where}: {type(a)} vs {type(b)}"
    if isinstance(a, np.ndarray):
        assert (a.dtype, a.shape) == (b.dtype, b.shape), where
        if a.dtype == object:
            for i, (x, y) in enumerate(zip(a.ravel(), b.ravel())):
                assert_same(x, y, f"{where}[{i}]")
        else:
            np.testing.assert_array_equal(a, b, err_msg=where)
    elif isinstance(a, np.random.Generator):
        assert_same(a.bit_generator.state, b.bit_generator.state, f"{where}.bit_generator.state")
    elif isinstance(a, (list, tuple)):
        assert len(a) == len(b), where
        for i, (x, y) in enumerate(zip(a, b)):
            assert_same(x, y, f"{where}[{i}]")
    elif isinstance(a, dict):
        assert list(a) == list(b), where
        for key in a:
            assert_same(a[key], b[key], f"{where}[{key!r}]")
    elif isinstance(a, BaseEstimator):
        assert_same(a.get_params(deep=False), b.get_params(deep=False), f"{where}.params")
        assert_same(state_of(a), state_of(b), f"{where}.state")
    elif isinstance(a, (float, np.floating)) and math.isnan(a):
        assert math.isnan(b), where
    else:
        assert a == b, where
        if isinstance(a, float):
            assert math.copysign(1, a) == math.copysign(1, b), where


@pytest.fixture
def saved(tmp_path):
    """A saved network, its path and its bytes."""
    model = make_network()
    path = tmp_path / "network.safetensors"
    save(model, path)
    return model, path, path.read_bytes()


def test_round_trip_keeps_params_and_every_state_attribute(saved):
    model, path, _ = saved
    loaded = load(path)
    assert_same(model, loaded)
    assert not hasattr(loaded, "_cache")
    assert loaded.schedule.r == float("inf")


def test_loaded_generators_continue_bit_identically(saved):
    model, path, _ = saved
    loaded = load(path)
    for a, b in [(model, loaded), (model.layer_, loaded.layer_), (model.layers_[1], loaded.layers_[1])]:
        np.testing.assert_array_equal(a._rng.random(5), b._rng.random(5))
        draw = {"low": 1000, "size": 3, "dtype": np.int32}
        np.testing.assert_array_equal(a._rng.integers(**draw), b._rng.integers(**draw))
    X = np.ones((2, 3))
    np.testing.assert_array_equal(model.layer_.partial_fit(X).weights_, loaded.layer_.partial_fit(X).weights_)


@pytest.mark.parametrize("bit_generator", ["PCG64", "PCG64DXSM", "MT19937", "Philox", "SFC64"])
def test_every_numpy_bit_generator_round_trips(tmp_path, bit_generator):
    model = Layer(bit_generator=bit_generator, random_state=5).partial_fit(np.ones((1, 2)))
    save(model, tmp_path / "layer.st")
    loaded = load(tmp_path / "layer.st")
    assert type(loaded._rng.bit_generator).__name__ == bit_generator
    np.testing.assert_array_equal(model._rng.random(8), loaded._rng.random(8))


def test_unfitted_model_round_trips(tmp_path):
    save(Network(alpha=0.25), str(tmp_path / "empty.st"))
    loaded = load(str(tmp_path / "empty.st"))
    assert loaded.get_params() == Network(alpha=0.25).get_params()
    assert state_of(loaded) == {}


def test_loaded_arrays_are_writable(saved):
    loaded = load(saved[1])
    for name, value in state_of(loaded).items():
        if isinstance(value, np.ndarray):
            assert value.flags.writeable, name
    loaded.weights_ += 1.0


def test_metadata_layout(saved):
    _, path, _ = saved
    with safetensors.safe_open(path, framework="numpy") as handle:
        metadata, names = handle.metadata(), set(handle.keys())
    assert set(metadata) == {"format", "format_version", "class", "params", "state", "checksum"}
    assert metadata["format"] == "cortexdev" and metadata["format_version"] == "1"
    assert metadata["class"] == f"{Network.__module__}.Network"
    params = json.loads(metadata["params"])
    assert params["sizes"] == {"$type": "tuple", "items": [3, 2]}
    assert params["schedule"]["$type"] == "dataclass"
    assert params["schedule"]["fields"]["r"] == {"$type": "float", "value": "inf"}
    state = json.loads(metadata["state"])
    assert state["weights_"] == {"$type": "array", "tensor": "weights_", "dtype": "<f8", "shape": [2, 3]}
    assert state["layer_"]["$type"] == "learner"
    assert {"weights_", "energy_", "layer_.weights_", "layers_.1.ages_", "layer_._rng.state.state.key"} <= names
    assert len(metadata["checksum"]) == 64


@pytest.mark.parametrize("failing", ["fsync", "replace"])
def test_failed_save_leaves_existing_file_untouched(saved, monkeypatch, failing):
    _, path, before = saved

    def fail(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(os, failing, fail)
    with pytest.raises(OSError, match="disk full"):
        save(Network(alpha=0.9), path)
    assert path.read_bytes() == before
    assert os.listdir(path.parent) == [path.name]


def test_save_of_unsupported_state_leaves_existing_file_untouched(saved):
    model, path, before = saved
    model.bad_ = {1, 2}
    with pytest.raises(TypeError):
        save(model, path)
    assert path.read_bytes() == before
    assert os.listdir(path.parent) == [path.name]


def test_saved_file_permissions_follow_the_umask(saved):
    umask = os.umask(0)
    os.umask(umask)
    assert saved[1].stat().st_mode & 0o777 == 0o666 & ~umask


def test_missing_file_raises_file_not_found(tmp_path):
    with pytest.raises(FileNotFoundError):
        load(tmp_path / "absent.st")


@pytest.mark.parametrize("keep", [0, 4, 8, 40, 0.5, -1])
def test_truncated_file_raises_value_error_naming_it(saved, keep):
    _, path, data = saved
    path.write_bytes(data[: int(len(data) * keep) if isinstance(keep, float) else keep % len(data)])
    with pytest.raises(ValueError, match=str(path)):
        load(path)


def test_flipped_tensor_byte_fails_the_checksum(saved):
    _, path, data = saved
    path.write_bytes(data[:-1] + bytes([data[-1] ^ 1]))
    with pytest.raises(ValueError, match="checksum") as error:
        load(path)
    assert str(path) in str(error.value)


def test_every_single_flipped_byte_is_detected(tmp_path):
    model = Layer(n_neurons=2, random_state=0).partial_fit(np.ones((1, 2)))
    path = tmp_path / "small.st"
    save(model, path)
    data = path.read_bytes()
    for i in range(len(data)):
        path.write_bytes(data[:i] + bytes([data[i] ^ 0x01]) + data[i + 1 :])
        with pytest.raises(ValueError, match=str(path)):
            load(path)


@pytest.mark.parametrize("seed", range(5))
def test_random_junk_raises_value_error(tmp_path, seed):
    path = tmp_path / "junk.st"
    path.write_bytes(np.random.default_rng(seed).bytes(64 + 300 * seed))
    with pytest.raises(ValueError, match=str(path)):
        load(path)


@pytest.mark.parametrize("metadata", [None, {"format": "pt"}, {"format": "cortexdev"}])
def test_foreign_safetensors_file_raises_value_error(tmp_path, metadata):
    path = tmp_path / "foreign.st"
    safetensors.numpy.save_file({"weight": np.ones(3)}, path, metadata=metadata)
    with pytest.raises(ValueError, match=str(path)):
        load(path)


def test_tensor_of_a_dtype_numpy_lacks_raises_value_error(tmp_path):
    metadata = {key: "1" for key in ("class", "params", "state", "checksum")}
    metadata.update(format="cortexdev", format_version="1")
    header = json.dumps({"__metadata__": metadata, "w_": {"dtype": "BF16", "shape": [2], "data_offsets": [0, 4]}})
    header = header.encode()
    header += b" " * (-len(header) % 8)
    path = tmp_path / "bf16.st"
    path.write_bytes(len(header).to_bytes(8, "little") + header + bytes(4))
    with pytest.raises(ValueError, match=str(path)):
        load(path)


@pytest.mark.parametrize("version, message", [("2", "reads format version.s. 1"), ("one", "malformed")])
def test_unsupported_format_version_raises_value_error(saved, version, message):
    _, path, _ = saved
    with safetensors.safe_open(path, framework="numpy") as handle:
        metadata = handle.metadata()
        tensors = {name: handle.get_tensor(name) for name in handle.keys()}
    safetensors.numpy.save_file(tensors, path, metadata={**metadata, "format_version": version})
    with pytest.raises(ValueError, match=message) as error:
        load(path)
    assert str(path) in str(error.value)


def test_unregistered_class_on_load_raises_value_error(saved, monkeypatch):
    _, path, _ = saved
    monkeypatch.delitem(cortexdev.io._REGISTRY, f"{Layer.__module__}.Layer")
    with pytest.raises(ValueError, match="Layer' is not registered") as error:
        load(path)
    assert str(path) in str(error.value)


def cortexdev_learner(module):
    """A learner class that claims to live in a cortexdev module, registered."""
    cls = type("Remote", (BaseEstimator,), {"__init__": lambda self, size=1: setattr(self, "size", size)})
    cls.__module__ = module
    return register(cls)


def test_unregistered_class_of_a_learner_module_is_imported_then_found(tmp_path, monkeypatch):
    cls = cortexdev_learner("cortexdev.remote_module")
    save(cls(size=4), tmp_path / "remote.st")
    monkeypatch.delitem(cortexdev.io._REGISTRY, "cortexdev.remote_module.Remote")
    monkeypatch.setattr(cortexdev.io, "LEARNER_MODULES", (*cortexdev.io.LEARNER_MODULES, "cortexdev.remote_module"))
    imported = []

    def import_module(name):
        imported.append(name)
        cortexdev.io._REGISTRY["cortexdev.remote_module.Remote"] = cls

    monkeypatch.setattr(cortexdev.io.importlib, "import_module", import_module)
    assert load(tmp_path / "remote.st").size == 4
    assert imported == ["cortexdev.remote_module"]


def test_unknown_cortexdev_class_raises_value_error(tmp_path, monkeypatch):
    cls = cortexdev_learner("cortexdev.no_such_module")
    save(cls(), tmp_path / "ghost.st")
    monkeypatch.delitem(cortexdev.io._REGISTRY, "cortexdev.no_such_module.Remote")
    with pytest.raises(ValueError, match="'cortexdev.no_such_module.Remote' is not registered"):
        load(tmp_path / "ghost.st")


def test_foreign_class_names_are_never_imported(saved, monkeypatch):
    _, path, _ = saved
    monkeypatch.delitem(cortexdev.io._REGISTRY, f"{Network.__module__}.Network")
    monkeypatch.setattr(cortexdev.io.importlib, "import_module", pytest.fail)
    with pytest.raises(ValueError, match="not registered"):
        load(path)


class Unregistered(BaseEstimator):
    def __init__(self, size=1):
        self.size = size


def test_saving_an_unregistered_class_raises_type_error(tmp_path):
    with pytest.raises(TypeError, match="Unregistered is not registered"):
        save(Unregistered(), tmp_path / "x.st")
    model = make_network()
    model.helper_ = Unregistered()
    with pytest.raises(TypeError, match="helper_: class .*Unregistered is not registered"):
        save(model, tmp_path / "x.st")


@pytest.mark.parametrize(
    "value, where, type_name",
    [
        ({1, 2}, "bad_", "set"),
        (object(), "bad_", "object"),
        ([1, lambda: 0], "bad_.1", "function"),
        ({"k": b"bytes"}, "bad_.k", "bytes"),
        (np.array([1, {2}], dtype=object), "bad_.1", "set"),
        (np.ma.masked_array([1, 2], mask=[0, 1]), "bad_", "MaskedArray"),
        (collections.namedtuple("Pair", "a b")(1, 2), "bad_", "Pair"),
        (np.zeros(2, dtype=[("a", "i4")]), "bad_", "dtype"),
        (np.random.RandomState(0), "bad_", "RandomState"),
    ],
)
def test_unsupported_attribute_raises_type_error_naming_it(tmp_path, value, where, type_name):
    model = make_network()
    model.bad_ = value
    with pytest.raises(TypeError, match=f"cannot save {where}: .*{type_name}"):
        save(model, tmp_path / "x.st")


def test_circular_reference_raises_type_error(tmp_path):
    model = make_network()
    model.loop_ = [1]
    model.loop_.append(model.loop_)
    with pytest.raises(TypeError, match="loop_.1: it contains itself"):
        save(model, tmp_path / "x.st")


def test_nothing_is_pickled(saved, monkeypatch):
    model, path, _ = saved

    def forbidden(*args, **kwargs):
        raise AssertionError("pickle was used")

    for name in ("load", "loads", "dump", "dumps", "Unpickler", "Pickler"):
        monkeypatch.setattr(pickle, name, forbidden)
    save(model, path)
    assert_same(model, load(path))


def test_docstring_examples_run():
    assert doctest.testmod(cortexdev.io, optionflags=doctest.NORMALIZE_WHITESPACE).failed == 0


# ---------------------------------------------------------------- files written by a tamperer (issue 15)
def tampered(path, edit_params=None, edit_state=None, tensors=None):
    """Rewrite the file at ``path`` as a tamperer would: metadata or tensors edited, the checksum recomputed."""
    with safetensors.safe_open(path, framework="numpy") as handle:
        metadata = handle.metadata()
        stored = {name: handle.get_tensor(name) for name in handle.keys()}
    stored.update(tensors or {})
    for key, edit in (("params", edit_params), ("state", edit_state)):
        if edit is not None:
            tree = json.loads(metadata[key])
            edit(tree)
            metadata[key] = json.dumps(tree)
    metadata["checksum"] = cortexdev.io._checksum(metadata, stored)
    safetensors.numpy.save_file(stored, path, metadata=metadata)


def small_wwn():
    from cortexdev.wwn import WhereWhatNetwork

    rng = np.random.default_rng(0)
    net = WhereWhatNetwork(n_types=2, input_size=8, object_size=5, v2_depth=1, pp_grid=(2, 2), it_grid=(2, 2),
                           n_iterations=1, random_state=0)
    return net.partial_fit(rng.random((3, 8, 8)), rng.integers(0, 4, (3, 2)), np.array([0, 1, 0]))


def test_a_wwn_whose_crs_is_a_row_short_is_refused_naming_the_array(tmp_path):
    path = tmp_path / "wwn.st"
    save(small_wwn(), path)
    crs = load(path).v2_crs_

    def shorten(state):
        state["v2_crs_"]["shape"][0] -= 1

    tampered(path, edit_state=shorten, tensors={"v2_crs_": np.ascontiguousarray(crs[:-1])})
    with pytest.raises(ValueError, match=r"v2_crs_ must be a float64 array of shape \(16, 64\), got float64 of shape \(15, 64\)"):
        load(path)


def test_a_nested_learner_is_checked_and_named(tmp_path):
    from cortexdev.pathway import SensorimotorPathway

    X = np.random.default_rng(0).random((12, 3)) + np.arange(12)[:, None] % 2
    path = tmp_path / "pathway.st"
    save(SensorimotorPathway(grid=(2, 2), sparse_coding=False).fit(X, np.arange(12) % 2), path)

    def age_zero(state):
        state["layer2_"]["state"]["ages_"]["tensor"] = "layer2_.ages_"

    tampered(path, edit_state=age_zero, tensors={"layer2_.ages_": np.array([1, 0, 3, 2], dtype=np.int64)})
    with pytest.raises(ValueError, match=r"layer2_ \(InPlaceLayer\).*ages_ must hold values in \[1, "):
        load(path)


def test_a_tree_whose_child_index_points_past_the_nodes_is_refused(tmp_path):
    from cortexdev.tree import LBIHDRClassifier

    X = np.random.default_rng(0).random((40, 2))
    model = LBIHDRClassifier(n_clusters=2, capacity=4, random_state=0).fit(X, X[:, 0] > 0.5)
    path = tmp_path / "tree.st"
    save(model, path)
    internal = next(i for i, node in enumerate(model.tree_.nodes_) if not node.is_leaf)
    name = f"tree_.nodes_.{internal}.children_"
    children = model.tree_.nodes_[internal].children_.copy()
    children[0] = len(model.tree_.nodes_)
    tampered(path, tensors={name: children})
    with pytest.raises(ValueError, match=rf"nodes_\[{internal}\].children_ holds {children[0]}"):
        load(path)


def test_a_forged_size_is_refused_before_the_constructor_allocates_it(tmp_path, monkeypatch):
    from cortexdev.plasticity import AmnesicMeanCovariance

    path = tmp_path / "acc.st"
    save(AmnesicMeanCovariance(2).update(np.ones((3, 2))), path)
    tampered(path, edit_params=lambda params: params.update(n_features=10**6))  # a 7.3 TiB covariance
    constructed = []
    monkeypatch.setattr(AmnesicMeanCovariance, "__init__", lambda self, *a, **k: constructed.append(a or k))
    with pytest.raises(ValueError, match=r"mean_ must be a float64 array of shape \(1000000,\), got float64 of shape \(2,\)"):
        load(path)
    assert constructed == []


@pytest.mark.parametrize("declared", [[2**40, 3], [0, 2**40]])
def test_a_declared_shape_larger_than_the_file_is_refused(saved, declared):
    _, path, _ = saved
    size = path.stat().st_size

    def forge(state):
        state["weights_"]["shape"] = declared

    tampered(path, edit_state=forge, tensors={"weights_": np.zeros(declared if declared[0] == 0 else (0, 3))})
    with pytest.raises(ValueError, match=rf"shape \[.*\] is not a list of sizes from 0 to the file's \d+ bytes"):
        load(path)
    assert size < 2**40


@pytest.mark.parametrize("depth", [cortexdev.io.MAX_NESTING + 1, 500, 100_000])
def test_metadata_nested_too_deep_is_refused_before_parsing(saved, depth):
    _, path, _ = saved
    with safetensors.safe_open(path, framework="numpy") as handle:
        metadata = handle.metadata()
        stored = {name: handle.get_tensor(name) for name in handle.keys()}
    metadata["state"] = metadata["state"][:-1] + ', "deep_": ' + "[" * depth + "1" + "]" * depth + "}"
    metadata["checksum"] = cortexdev.io._checksum(metadata, stored)
    safetensors.numpy.save_file(stored, path, metadata=metadata)
    with pytest.raises(ValueError, match=f"nested more than {cortexdev.io.MAX_NESTING} levels"):
        load(path)


def test_brackets_inside_strings_do_not_count_as_nesting(tmp_path):
    model = Network(name="[" * 1000 + '\\"{' * 100).fit(np.ones((2, 3)))
    save(model, tmp_path / "brackets.st")
    assert load(tmp_path / "brackets.st").name == model.name


def test_every_registered_learner_module_is_on_the_fixed_import_list():
    import pathlib

    import cortexdev

    root = pathlib.Path(cortexdev.__file__).parent
    registering = {
        ".".join(("cortexdev", *path.relative_to(root).with_suffix("").parts))
        for path in root.rglob("*.py")
        if "\n@register" in path.read_text()
    }
    assert registering
    for module in registering:
        assert any(module == owner or module.startswith(owner + ".") for owner in cortexdev.io.LEARNER_MODULES), module


@pytest.mark.parametrize("name", ["cortexdev.cli.app", "cortexdev.navigation.env.RoadEnv", "cortexdev.experiments.wwn.Config"])
def test_a_class_name_off_the_list_imports_nothing(saved, monkeypatch, name):
    _, path, _ = saved
    with safetensors.safe_open(path, framework="numpy") as handle:
        metadata = handle.metadata()
        stored = {key: handle.get_tensor(key) for key in handle.keys()}
    metadata["class"] = name
    metadata["checksum"] = cortexdev.io._checksum(metadata, stored)
    safetensors.numpy.save_file(stored, path, metadata=metadata)
    monkeypatch.setattr(cortexdev.io.importlib, "import_module", pytest.fail)
    with pytest.raises(ValueError, match=f"'{name}' is not registered"):
        load(path)


def test_a_fresh_process_loads_every_learner_through_the_fixed_list(tmp_path):
    import subprocess
    import sys

    from cortexdev.layers import InPlaceLayer

    save(InPlaceLayer(grid=(2, 2), n_inputs=3, random_state=0).initialize(), tmp_path / "layer.st")
    code = ("import sys, cortexdev.io as io; model = io.load(sys.argv[1]); "
            "print(type(model).__name__, 'cortexdev.cli' in sys.modules, 'gymnasium' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path / "layer.st")], capture_output=True, text=True,
                         env={**os.environ, "OPENBLAS_NUM_THREADS": "1"}, check=True)
    assert out.stdout.split() == ["InPlaceLayer", "False", "False"]


def test_a_save_killed_mid_write_leaves_a_temporary_that_the_next_save_removes(saved):
    import subprocess
    import sys

    model, path, before = saved
    code = ("import os, signal, sys, numpy as np, test_io; "
            "os.fsync = lambda fd: os.kill(os.getpid(), signal.SIGKILL); "
            "test_io.save(test_io.make_network(), sys.argv[1])")
    killed = subprocess.run([sys.executable, "-c", code, str(path)], cwd=os.path.dirname(__file__),
                            env={**os.environ, "OPENBLAS_NUM_THREADS": "1"}, capture_output=True)
    assert killed.returncode == -9, killed.stderr.decode()
    import re

    debris = [name for name in os.listdir(path.parent) if name != path.name]
    assert len(debris) == 1 and re.fullmatch(rf"\.{path.name}\.\d+\.[0-9a-f]{{16}}\.tmp", debris[0]), debris
    assert path.read_bytes() == before
    save(model, path)
    assert os.listdir(path.parent) == [path.name]


def test_a_temporary_of_a_live_process_is_left_alone(saved):
    model, path, _ = saved
    live = path.parent / f".{path.name}.{os.getpid()}.{'0' * 16}.tmp"
    live.write_bytes(b"being written")
    save(model, path)
    assert live.exists()


@pytest.mark.parametrize("interrupt", [KeyboardInterrupt, SystemExit, MemoryError])
def test_an_interrupted_save_removes_its_temporary(saved, monkeypatch, interrupt):
    model, path, before = saved

    def fail(*args, **kwargs):
        raise interrupt()

    monkeypatch.setattr(os, "fsync", fail)
    with pytest.raises(interrupt):
        save(model, path)
    assert path.read_bytes() == before
    assert os.listdir(path.parent) == [path.name]


def test_an_overwritten_file_keeps_its_permissions(saved):
    model, path, _ = saved
    os.chmod(path, 0o600)
    save(model, path)
    assert path.stat().st_mode & 0o777 == 0o600


def test_saving_through_a_symlink_replaces_its_target_and_keeps_the_link(saved, tmp_path):
    model, path, _ = saved
    link = tmp_path / "elsewhere" / "link.st"
    link.parent.mkdir()
    link.symlink_to(path)
    model.loss_ = 0.75
    save(model, link)
    assert link.is_symlink() and os.readlink(link) == str(path)
    assert load(path).loss_ == 0.75
    assert sorted(os.listdir(path.parent)) == ["elsewhere", path.name] and os.listdir(link.parent) == ["link.st"]


def test_the_directory_is_flushed_after_the_rename(saved, monkeypatch):
    import stat

    model, path, _ = saved
    calls = []
    replace, fsync = os.replace, os.fsync
    monkeypatch.setattr(os, "replace", lambda *args: (calls.append("replace"), replace(*args))[1])
    monkeypatch.setattr(os, "fsync", lambda fd: (calls.append("dir" if stat.S_ISDIR(os.fstat(fd).st_mode) else "file"),
                                                 fsync(fd))[1])
    save(model, path)
    assert calls == ["file", "replace", "dir"]
