"""Every learner refuses each kind of bad call with ValueError or TypeError and is left bit for bit as it was.

One table of learners, each trained a little on small synthetic data; one
list of bad-call kinds (NaN, infinity, values past ``MAX_MAGNITUDE``, a wrong
width, an empty batch, bad labels or targets, bad parameters, ``fit`` on bad
data). The state is compared bitwise: every attribute, arrays by their bytes,
nested learners and their generators recursively. Each call is also made on a
new, unfitted learner, which must not create any state.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pytest

from cortexdev._checks import MAX_MAGNITUDE
from cortexdev.decomposition import CCIPCA
from cortexdev.layers import InPlaceLayer
from cortexdev.motivation import MotivationalSystem
from cortexdev.navigation.agent import NavigationAgent
from cortexdev.pathway import FilterBank, SensorimotorPathway, SparseCoder
from cortexdev.plasticity import AmnesicMeanCovariance
from cortexdev.tree import IHDRClassifier, IHDRRegressor, LBIHDRClassifier, LBIHDRRegressor
from cortexdev.wwn import WhereWhatNetwork

KINDS = ("nan", "inf", "overflow", "width", "empty", "labels", "params", "fit")
ON_FRESH = ("nan", "inf", "overflow", "empty", "params", "fit")
"""Kinds that are bad for an unfitted learner too (a width or a label kind is fixed by the first call)."""


def state(value, seen=None):
    """A bitwise, comparable picture of ``value``: arrays by dtype, shape and bytes, objects by their attributes."""
    seen = {} if seen is None else seen
    if isinstance(value, np.ndarray):
        if value.dtype == object:
            return ("object array", value.shape, tuple(state(item, seen) for item in value.ravel()))
        return ("array", value.dtype.str, value.shape, value.tobytes())
    if isinstance(value, np.random.Generator):
        return ("generator", repr(value.bit_generator.state))
    if isinstance(value, (bool, int, float, complex, str, bytes, type(None), np.generic)):
        return (type(value).__name__, repr(value))
    if isinstance(value, (list, tuple)):
        return (type(value).__name__, tuple(state(item, seen) for item in value))
    if isinstance(value, dict):
        return ("dict", tuple(sorted((repr(k), state(v, seen)) for k, v in value.items())))
    if isinstance(value, type):
        return ("type", repr(value))
    if id(value) in seen:  # shared or cyclic references: the same object again
        return ("seen", seen[id(value)])
    seen[id(value)] = len(seen)
    attributes = getattr(value, "__dict__", None)
    if attributes is None:
        return ("other", repr(value))
    return (type(value).__qualname__, state(dict(attributes), seen))


@dataclass
class Learner:
    """How to build, train and call one learner.

    ``X`` is the float array of a good batch that the data kinds corrupt,
    ``rest`` the other arguments of the batch (labels, targets, ...), each
    sliced with X for an empty batch; ``learn(model, X, rest)`` is its
    learning call and ``fit(model, X, rest)`` its fit, if it has one.
    """

    make: Callable
    X: np.ndarray
    rest: tuple
    learn: Callable
    fit: Callable | None = None
    bad_rest: list = field(default_factory=list)
    """Good X with bad labels or targets: (description, rest)."""
    fitted_only: tuple = ()
    """The descriptions of ``bad_rest`` that are bad only against what was learned (``fit`` takes them)."""
    bad_params: list = field(default_factory=list)
    """Parameters to set (``set_params``, or the attributes of a learner without it) before each of ``learn``
    and ``param_calls``."""
    param_calls: list = field(default_factory=list)
    queries: list = field(default_factory=list)
    """Other calls that take X: ``query(model, X)`` (predict, transform, ...)."""
    extra: dict = field(default_factory=dict)
    """More bad calls by kind: ``kind -> [(description, call(model))]``."""
    corrupt_learn: bool = True
    """Whether ``learn`` on corrupted X is one call (False: it makes good calls before the bad one)."""


def _blobs(n, d, seed=0):
    rng = np.random.default_rng(seed)
    y = rng.integers(0, 2, n)
    return np.array([[4.0] * d, [0.5] * d])[y] + rng.normal(0, 0.5, (n, d)) + 1.0, y


def _layer():
    X, _ = _blobs(8, 4)
    Z = np.eye(2)[np.arange(8) % 2]
    bad_response = np.full((8, 9), 0.5)
    return Learner(
        make=lambda: InPlaceLayer(grid=(3, 3), n_inputs=4, n_top=2, alpha=0.3, neighbourhood=(3, 3), random_state=0),
        X=X, rest=(Z,), learn=lambda m, X, r: m.update(X, *r),
        bad_rest=[("top-down NaN", (np.where(Z == 1, np.nan, Z),)), ("top-down too wide", (np.ones((8, 3)),)),
                  ("top-down 1e300", (Z * 1e300,))],
        bad_params=[{"alpha": 2.0}, {"k": 0}, {"k": 10}, {"init": "ones"}, {"neighbourhood": (2, 2)},
                    {"g_slope": -1.0}, {"schedule": "fast"}, {"grid": (0, 3)}],
        queries=[lambda m, X: m.pre_response(X), lambda m, X: m.respond(X),
                 lambda m, X: m.learn(X, response=bad_response)],
        extra={
            "nan": [("response NaN", lambda m: m.learn(X, response=bad_response * np.nan))],
            "overflow": [("response 1e300", lambda m: m.learn(X, response=bad_response * 1e300))],
            "width": [("response too wide", lambda m: m.learn(X, response=np.ones((8, 10))))],
            "params": [("k=0 in respond", lambda m: m.respond(X, k=0)), ("k=0 in update", lambda m: m.update(X, k=0))],
        },
    )


def _ccipca():
    X = np.random.default_rng(0).normal(size=(20, 3)) * [3.0, 1.0, 0.3]
    return Learner(
        make=lambda: CCIPCA(n_components=2), X=X, rest=(), learn=lambda m, X, r: m.partial_fit(X),
        fit=lambda m, X, r: m.fit(X),
        bad_params=[{"n_components": 0}, {"n_components": 4}, {"n_components": "2"}, {"schedule": "fast"}],
        queries=[lambda m, X: m.transform(X)],
    )


def _amnesic():
    X = np.random.default_rng(0).normal(size=(10, 3))
    return Learner(
        make=lambda: AmnesicMeanCovariance(3), X=X, rest=(), learn=lambda m, X, r: m.update(X),
        bad_params=[{"schedule": "fast"}],
        extra={"labels": [("strings", lambda m: m.update(np.array([["a", "b", "c"]])))]},
    )


def _tree(cls):
    X, y = _blobs(30, 3)
    n = len(X)
    classifier = cls in (IHDRClassifier, LBIHDRClassifier)
    if classifier:
        bad = [("strings", (np.array(["a", "b"])[y],)), ("numeric strings", (y.astype(str),)),
               ("unknown label", (np.full(n, 7),)), ("continuous", (y + 0.5,)), ("one short", (y[:-1],))]
    else:
        y = X.sum(axis=1)
        targets = y.astype(str)
        targets[n // 2] = "x"
        bad = [("unparsable strings", (targets,)), ("NaN targets", (np.where(y > 8, np.nan, y),)),
               ("1e300 targets", (y * 1e300,)), ("two outputs", (np.column_stack([y, y]),)), ("one short", (y[:-1],))]
    return Learner(
        make=lambda: cls(n_clusters=3, capacity=8, random_state=0), X=X, rest=(y,),
        learn=lambda m, X, r: m.partial_fit(X, *r), fit=lambda m, X, r: m.fit(X, *r), bad_rest=bad,
        fitted_only=("strings", "numeric strings", "unknown label", "two outputs"),
        bad_params=[{"capacity": 0}, {"n_clusters": 0}, {"n_neighbors": 0}, {"merge_threshold": -1.0},
                    {"capacity": 2.5}, {"schedule": "fast"}],
        queries=[lambda m, X: m.predict(X), lambda m, X: m.kneighbors(X)],
    )


def _motivation():
    def make():
        return MotivationalSystem(n_actions=3, n_neighbors=2, random_state=0)

    def learn(m, X, r):
        for t, value in enumerate(X):
            m.observe_states([t % 4, (t + 1) % 4])
            m.reward(float(value), m.act())
        m.end_episode()

    def rewards(value):
        return [("reward", lambda m: m.reward(value, 0)), ("update reward", lambda m: m.update([0], 0, value, 0.0)),
                ("update next value", lambda m: m.update([0], 0, 1.0, value))]

    return Learner(
        make=make, X=np.array([1.0, -1.0, 1.0, 1.0, -1.0, 1.0]), rest=(), learn=learn, corrupt_learn=False,
        bad_params=[{"discount": 2.0}, {"n_neighbors": 0}, {"schedule": "fast"}, {"temperature": "hot"},
                    {"initial_value": np.nan}, {"initial_value": 1e300}],
        extra={
            "nan": rewards(np.nan), "inf": rewards(np.inf), "overflow": rewards(1e300),
            "width": [("three states for a queue of two", lambda m: m.observe_states([0, 1, 2]))],
            "empty": [("no states", lambda m: m.observe_states([])), ("update no states", lambda m: m.update([], 0, 1.0, 0.0))],
            "labels": [("negative state", lambda m: m.observe_states([-1])),
                       ("float state", lambda m: m.observe_states([0.5])),
                       ("state past max_states", lambda m: m.observe_states([10**9])),
                       ("unknown state", lambda m: m.update([99], 0, 1.0, 0.0)),
                       ("action out of range", lambda m: m.reward(1.0, 5)),
                       ("action not an int", lambda m: m.reward(1.0, "a"))],
        },
        param_calls=[("observe", lambda m: m.observe_states([0])), ("update", lambda m: m.update([0], 0, 1.0, 0.0)),
                     ("reward", lambda m: m.reward(1.0, 0))],
    )


def _pathway():
    X, y = _blobs(30, 4)
    return Learner(
        make=lambda: SensorimotorPathway(grid=(3, 3), sparse_coding=False), X=X, rest=(y,),
        learn=lambda m, X, r: m.partial_fit(X, *r), fit=lambda m, X, r: m.fit(X, *r),
        bad_rest=[("strings", (np.array(["a", "b"])[y],)), ("numeric strings", (y.astype(str),)),
                  ("continuous", (y + 0.5,)), ("one short", (y[:-1],))],
        fitted_only=("strings", "numeric strings"),
        bad_params=[{"alpha": 2.0}, {"k": 0}, {"grid": (0, 3)}, {"neighbourhood": (2, 2)}, {"coder": "gabor"},
                    {"sparse_coding": "no"}, {"schedule": "fast"}, {"recruit": "best"}, {"readout_k": 0},
                    {"sharpness": -1.0}, {"centre": "yes"}, {"tied_weights": False}],
        queries=[lambda m, X: m.predict(X)],
        # An all-zero sample is legal (a blank window): it teaches nothing, so the call is not "bad".
        extra={"labels": [("string classes", lambda m: m.partial_fit(X, y, classes=["a"]))]},
    )


def _filter_bank():
    X = np.random.default_rng(0).random((60, 9))
    return Learner(
        make=lambda: FilterBank(patch_size=3), X=X, rest=(), learn=lambda m, X, r: m.fit_whitening(X),
        queries=[lambda m, X: m.whiten(X)],
        extra={"empty": [("one patch", lambda m: m.fit_whitening(X[:1]))],
               "params": [("n_components too large", lambda m: m.fit_whitening(X, n_components=20)),
                          ("n_components zero", lambda m: m.fit_whitening(X, n_components=0))]},
    )


def _wwn():
    rng = np.random.default_rng(0)
    n = 8
    images = rng.random((n, 8, 8))
    P, T = rng.integers(0, 4, (n, 2)), np.arange(n) % 2
    return Learner(
        make=lambda: WhereWhatNetwork(n_types=2, input_size=8, object_size=5, v2_depth=1, pp_grid=(2, 2),
                                      it_grid=(2, 2), neighbourhood_samples=4, surround_sigma=1.0, random_state=0),
        X=images, rest=(P, T), learn=lambda m, X, r: m.partial_fit(X, *r), fit=lambda m, X, r: m.fit(X, *r),
        bad_rest=[("position off the grid", (P + 4, T)), ("float positions", (P + 0.5, T)),
                  ("type out of range", (P, T + 2)), ("types one short", (P, T[:-1]))],
        bad_params=[{"gamma_v2": 2.0}, {"n_iterations": 0}, {"n_iterations": 10**9}, {"pulvinar_winner": "x"},
                    {"init": "ones"}, {"surround_sigma": -1.0}, {"schedule": "fast"}],
        queries=[lambda m, X: m.predict(X)],
        extra={"params": [(f"epochs={epochs!r}", lambda m, e=epochs: m.fit(images, P, T, epochs=e))
                          for epochs in ("2", 0, -1, 1.5, True, None)]},
    )


def _agent():
    rng = np.random.default_rng(0)
    n = 6
    views = rng.integers(0, 256, (n, 80, 160, 3), dtype=np.uint8)
    paths = np.cumsum(rng.normal(0, 1, (n, 10, 2)), axis=1)
    types, headings = rng.integers(0, 10, (n, 6)), rng.normal(0, 0.1, n)
    return Learner(
        make=lambda: NavigationAgent(covert_epochs=1, capacity=20, n_neighbors=2, attend_neighbors=3, random_state=0),
        X=paths, rest=(views, types, headings),
        learn=lambda m, X, r: m.partial_fit(r[0], X, *r[1:]), fit=lambda m, X, r: m.fit(r[0], X, *r[1:]),
        bad_rest=[("float views", (views.astype(np.float32), types, headings)),
                  ("views cut", (views[:, :40], types, headings)), ("type out of range", (views, types + 10, headings)),
                  ("NaN headings", (views, types, headings * np.nan)),
                  ("1e300 headings", (views, types, headings * 1e300)), ("headings one short", (views, types, headings[:-1]))],
        bad_params=[{"capacity": 0}, {"n_types": 1}, {"discount": 2.0}, {"heading_tree": "cart"},
                    {"merge_threshold": -1.0}, {"covert_epochs": 0}, {"covert_epochs": 10**9}],
        queries=[lambda m, X: m.predict(views, X)],
    )


LEARNERS = {
    "InPlaceLayer": _layer, "CCIPCA": _ccipca, "AmnesicMeanCovariance": _amnesic,
    "IHDRClassifier": functools.partial(_tree, IHDRClassifier), "IHDRRegressor": functools.partial(_tree, IHDRRegressor),
    "LBIHDRClassifier": functools.partial(_tree, LBIHDRClassifier),
    "LBIHDRRegressor": functools.partial(_tree, LBIHDRRegressor),
    "MotivationalSystem": _motivation, "SensorimotorPathway": _pathway, "FilterBank": _filter_bank,
    "WhereWhatNetwork": _wwn, "NavigationAgent": _agent,
}


@functools.cache
def learner(name: str) -> Learner:
    return LEARNERS[name]()


@functools.cache
def trained(name: str):
    spec = learner(name)
    model = spec.make()
    spec.learn(model, spec.X, spec.rest)
    spec.learn(model, spec.X[::-1].copy(), tuple(part[::-1].copy() for part in spec.rest))
    return model


def _corrupt(X: np.ndarray, kind: str) -> list:
    """Copies of X corrupted by ``kind``."""
    X = np.asarray(X, dtype=np.float64)
    if kind in ("nan", "inf"):
        bad = X.copy()
        bad.flat[X.size // 2] = np.nan if kind == "nan" else -np.inf
        return [bad]
    if kind == "overflow":
        return [X * 1e300, X / np.abs(X).max() * MAX_MAGNITUDE * 10]
    if kind == "width":
        return [X[..., :-1].copy(), np.concatenate([X, X[..., :1]], axis=-1)]
    if kind == "empty":
        return [X[:0]]
    return []


def bad_calls(spec: Learner, kind: str) -> list:
    """(description, call(model)) for every bad call of ``kind`` (params: (description, params, call))."""
    calls = []
    if kind == "params":
        learn = [("learn", lambda m: spec.learn(m, spec.X, spec.rest))]
        for params in spec.bad_params:
            calls += [(f"{params} then {description}", params, call) for description, call in learn + spec.param_calls]
        return calls + [(description, {}, call) for description, call in spec.extra.get(kind, [])]
    for X in _corrupt(spec.X, kind) if spec.corrupt_learn else ():
        rest = tuple(part[: len(X)] for part in spec.rest)
        calls.append((f"learn {kind} {X.shape}", lambda m, X=X, rest=rest: spec.learn(m, X, rest)))
        calls += [(f"query {kind} {X.shape}", lambda m, X=X, q=query: q(m, X)) for query in spec.queries]
    if kind == "labels":
        calls += [(f"learn {d}", lambda m, r=rest: spec.learn(m, spec.X, r)) for d, rest in spec.bad_rest]
    if kind == "fit" and spec.fit is not None:
        for X in _corrupt(spec.X, "nan") + _corrupt(spec.X, "overflow"):
            calls.append(("fit on bad X", lambda m, X=X: spec.fit(m, X, spec.rest)))
        calls += [(f"fit {d}", lambda m, r=rest: spec.fit(m, spec.X, r)) for d, rest in spec.bad_rest
                  if d not in spec.fitted_only]
    return calls + list(spec.extra.get(kind, []))


def _set(model, params: dict) -> dict:
    """Set ``params`` (set_params, or the attributes of a learner without it); returns the old values."""
    old = {name: getattr(model, name) for name in params}
    if hasattr(model, "set_params"):
        model.set_params(**params)
    else:
        for name, value in params.items():
            setattr(model, name, value)
    return old


def _assert_refused(model, description, call, params=None):
    old = _set(model, params or {})
    try:
        before = state(model)
        with pytest.raises((ValueError, TypeError)):
            call(model)
        assert state(model) == before, f"{description} changed the state"
    finally:
        _set(model, old)


CASES = [(name, kind) for name in LEARNERS for kind in KINDS]


@pytest.mark.parametrize("name, kind", CASES, ids=[f"{name}-{kind}" for name, kind in CASES])
def test_a_bad_call_raises_and_changes_nothing(name, kind):
    spec = learner(name)
    calls = bad_calls(spec, kind)
    if not calls:
        pytest.skip(f"{name} takes no call of kind {kind}")
    models = [trained(name)] + ([spec.make()] if kind in ON_FRESH else [])
    for model in models:
        for entry in calls:
            description, call = entry[0], entry[-1]
            params = entry[1] if len(entry) == 3 else None
            _assert_refused(model, f"{description} ({'fitted' if model is models[0] else 'fresh'})", call, params)


def _float_arrays(picture):
    """The float arrays of a :func:`state` picture."""
    if isinstance(picture, tuple) and picture[:1] == ("array",):
        if np.dtype(picture[1]).kind == "f":
            yield np.frombuffer(picture[3], picture[1])
    elif isinstance(picture, tuple):
        for part in picture:
            yield from _float_arrays(part)


@pytest.mark.parametrize("name", LEARNERS)
def test_data_at_the_magnitude_bound_is_learned_and_keeps_the_state_finite(name):
    spec = learner(name)
    model = spec.make()
    spec.learn(model, spec.X, spec.rest)
    at_bound = spec.X / np.abs(spec.X).max() * MAX_MAGNITUDE
    spec.learn(model, at_bound, spec.rest)
    for array in _float_arrays(state(model)):
        assert np.isfinite(array).all(), name
    for query in spec.queries:
        for array in _float_arrays(state(query(model, at_bound))):
            assert np.isfinite(array).all(), name


def test_sparse_codes_of_windows_at_the_magnitude_bound_are_finite():
    rng = np.random.default_rng(0)
    bank = FilterBank(patch_size=16).fit_whitening(rng.random((600, 256)))
    bank.weights_ = rng.standard_normal((12, bank.whitening_.shape[0]))
    coder = SparseCoder(bank, k=3)
    windows = rng.random((2, 56, 56))
    codes = coder.transform(windows / windows.max() * MAX_MAGNITUDE)
    assert np.isfinite(codes).all() and (codes != 0).any()
    for bad in (windows * 1e300, windows * MAX_MAGNITUDE * 10):
        with pytest.raises(ValueError, match="magnitude"):
            coder.transform(bad)


@pytest.mark.parametrize("name", LEARNERS)
def test_tiny_and_subnormal_data_is_learned_and_keeps_the_state_finite(name):
    """Values near the bottom of float64 (1e-300, and subnormal 1e-310) underflow in squares and norms, not into NaN."""
    import warnings

    spec = learner(name)
    model = spec.make()
    spec.learn(model, spec.X, spec.rest)
    for scale in (1e-300, 1e-310):
        tiny = spec.X / np.abs(spec.X).max() * scale
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)  # no divide-by-zero or invalid value on the way
            spec.learn(model, tiny, spec.rest)
            answers = [query(model, tiny) for query in spec.queries]
        for array in _float_arrays(state(model)):
            assert np.isfinite(array).all(), (name, scale)
        for answer in answers:
            for array in _float_arrays(state(answer)):
                assert np.isfinite(array).all(), (name, scale)
