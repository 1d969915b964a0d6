"""Fuzz test of :func:`cortexdev.io.load`: a hostile file may be refused, but never crash the process.

A fitted model of every learner is saved, then mutated, seeded: truncated,
bytes flipped, a metadata value edited, a tensor's shape, dtype or values
edited, a value nested deeper than ``MAX_NESTING``, a size made huge; every
edit but the first two recomputes the checksum, as a tamperer would. Worker
processes load each variant and, where it loads, use it (``predict``, then
``partial_fit``, on small valid data). The outcomes allowed are a ValueError,
at load or at use, and a model that works; a signal (an abort, a segfault),
any other exception or a hang fails the test. The counts are printed (run
with ``-s`` to see them) and are in the message of a failure.

Parameters that set an amount of work (``n_iterations``, ``covert_epochs``,
``n_active``) are never made huge: a file may ask for a long run, which is
slowness, not a crash.

Run as a script (``python test_io_fuzz.py MANIFEST RESULTS``) it is the
worker: it loads and uses the variants the manifest lists and writes one
outcome a line.
"""

from __future__ import annotations

import collections
import copy
import faulthandler
import json
import os
import subprocess
import sys
import time
import warnings

import numpy as np
import pytest
import safetensors
import safetensors.numpy

from cortexdev import io

WORK_PARAMS = frozenset({"n_iterations", "covert_epochs", "n_active"})
HUGE = (2**40, 2**62, 2**63, 10**30)
DEFAULT_PER_LEARNER = 24
SLOW_PER_LEARNER = 720
BATCH = 400
WORKER_TIMEOUT = 900


# ------------------------------------------------------------------ the learners: fitted, and used
def _rng(seed=0):
    return np.random.default_rng(seed)


def _blobs(n=24, d=4, seed=0):
    rng = _rng(seed)
    y = np.arange(n) % 2
    return rng.random((n, d)) + 2.0 * y[:, None], y


def _bank():
    from cortexdev.pathway.filters import develop_filters

    images = [_rng(s).random((24, 24)) for s in range(2)]
    bank, _ = develop_filters(images, n_neurons=6, patch_size=4, n_samples=300, n_whitening_samples=200,
                              min_updates=0, random_state=0)
    return bank


def _windows(n=8, seed=0):
    rng = _rng(seed)
    y = np.arange(n) % 2
    return rng.random((n, 64)) + y[:, None] * np.linspace(0, 1, 64), y


def _stimuli(n=6, seed=0):
    rng = _rng(seed)
    positions = rng.integers(0, 4, size=(n, 2))
    types = np.arange(n) % 2
    images = rng.random((n, 8, 8))
    for image, (r, c), t in zip(images, positions, types):
        image[r : r + 5, c : c + 5] += 1.0 + t
    return images, positions, types


def _frames(n=3, n_types=3, seed=0):
    rng = _rng(seed)
    views = rng.integers(0, 256, size=(n, 80, 160, 3), dtype=np.uint8)
    paths = rng.random((n, 10, 2))
    types = rng.integers(0, n_types, size=(n, 6))
    headings = rng.normal(0.0, 0.1, n)
    return views, paths, types, headings


def make_layer():
    from cortexdev.layers import InPlaceLayer

    layer = InPlaceLayer(grid=(3, 3, 1), n_inputs=4, n_top=2, alpha=0.3, neighbourhood=(3, 3), random_state=0)
    layer.update(_rng().random((6, 4)), _rng(1).random((6, 2)))
    return layer


def use_layer(layer):
    layer.respond(_rng(2).random((3, 4)))
    layer.update(_rng(3).random((3, 4)), _rng(4).random((3, 2)))


def make_pathway():
    from cortexdev.pathway import SensorimotorPathway

    return SensorimotorPathway(grid=(3, 3), sparse_coding=False).fit(*_blobs())


def _predict_then_learn(model, X, y):
    model.predict(X)
    model.partial_fit(X, y)


def use_pathway(model):
    _predict_then_learn(model, *_blobs(6, seed=5))


def make_coded_pathway():
    from cortexdev.pathway import SensorimotorPathway, SparseCoder

    coder = SparseCoder(_bank(), k=3, window_size=8, stagger=4)
    return SensorimotorPathway(grid=(2, 2), coder=coder).fit(*_windows())


def use_coded_pathway(model):
    _predict_then_learn(model, *_windows(4, seed=6))


def make_coder():
    from cortexdev.pathway import SparseCoder

    return SparseCoder(_bank(), k=3, window_size=8, stagger=4).fit()


def use_coder(coder):
    coder.transform(_windows(3)[0])
    coder.fit()


def make_bank():
    return _bank()


def use_bank(bank):
    bank.whiten(_rng(7).random((3, 16)))
    bank.pixel_filters()
    bank.receptive_fields()


def make_wwn():
    from cortexdev.wwn import WhereWhatNetwork

    net = WhereWhatNetwork(n_types=2, input_size=8, object_size=5, v2_depth=1, pp_grid=(2, 2), it_grid=(2, 2),
                           n_iterations=2, surround_sigma=1.0, random_state=0)
    return net.partial_fit(*_stimuli())


def use_wwn(net):
    images, positions, types = _stimuli(3, seed=8)
    net.predict(images)
    net.predict(images, positions=positions)
    net.partial_fit(images, positions, types)


def make_ccipca():
    from cortexdev.decomposition import CCIPCA

    return CCIPCA(n_components=2).fit(_rng().standard_normal((30, 3)))


def use_ccipca(model):
    X = _rng(9).standard_normal((4, 3))
    model.transform(X)
    model.partial_fit(X)


def make_amnesic():
    from cortexdev.plasticity import AmnesicMeanCovariance

    return AmnesicMeanCovariance(3).update(_rng().random((10, 3)))


def use_amnesic(model):
    model.update(_rng(10).random((3, 3)))


def _tree(cls, regression):
    X = _rng().random((60, 3))
    y = X @ [1.0, -2.0, 0.5] if regression else (X[:, 0] > 0.5).astype(int) + (X[:, 1] > 0.5)
    return cls(n_clusters=3, capacity=6, random_state=0).fit(X, y)


def _use_tree(model, regression):
    X = _rng(11).random((4, 3))
    y = X[:, 0] if regression else np.array([0, 1, 2, 0])
    model.predict(X)
    model.kneighbors(X, n_neighbors=2)
    model.partial_fit(X, y)


def make_ihdr_classifier():
    from cortexdev.tree import IHDRClassifier

    return _tree(IHDRClassifier, False)


def make_lbihdr_classifier():
    from cortexdev.tree import LBIHDRClassifier

    return _tree(LBIHDRClassifier, False)


def make_ihdr_regressor():
    from cortexdev.tree import IHDRRegressor

    return _tree(IHDRRegressor, True)


def make_lbihdr_regressor():
    from cortexdev.tree import LBIHDRRegressor

    return _tree(LBIHDRRegressor, True)


def make_motivation():
    from cortexdev.motivation import MotivationalSystem

    system = MotivationalSystem(n_actions=3, n_neighbors=2, random_state=0)
    for states in ([0, 1], [2, 0], [1]):
        system.observe_states(states)
        system.reward(1.0, system.act())
    return system  # a reward is pending


def use_motivation(system):
    system.predict([0, 1])
    system.observe_states([1, 2])
    system.reward(-1.0, system.act())
    system.end_episode()


def make_agent():
    from cortexdev.navigation.agent import NavigationAgent

    agent = NavigationAgent(n_types=3, n_neighbors=2, covert_epochs=1, capacity=4, attend_neighbors=2, random_state=0)
    return agent.partial_fit(*_frames())


def use_agent(agent):
    views, paths, types, headings = _frames(2, seed=12)
    agent.predict(views, paths)
    agent.partial_fit(views, paths, types, headings)


LEARNERS = {
    "InPlaceLayer": (make_layer, use_layer),
    "SensorimotorPathway": (make_pathway, use_pathway),
    "SensorimotorPathway+SparseCoder": (make_coded_pathway, use_coded_pathway),
    "SparseCoder": (make_coder, use_coder),
    "FilterBank": (make_bank, use_bank),
    "WhereWhatNetwork": (make_wwn, use_wwn),
    "CCIPCA": (make_ccipca, use_ccipca),
    "AmnesicMeanCovariance": (make_amnesic, use_amnesic),
    "IHDRClassifier": (make_ihdr_classifier, lambda m: _use_tree(m, False)),
    "LBIHDRClassifier": (make_lbihdr_classifier, lambda m: _use_tree(m, False)),
    "IHDRRegressor": (make_ihdr_regressor, lambda m: _use_tree(m, True)),
    "LBIHDRRegressor": (make_lbihdr_regressor, lambda m: _use_tree(m, True)),
    "MotivationalSystem": (make_motivation, use_motivation),
    "NavigationAgent": (make_agent, use_agent),
}


# ------------------------------------------------------------------ mutations
def read(data: bytes):
    """(metadata, tensors) of a saved file's bytes."""
    loaded = safetensors.numpy.load(data)
    header = json.loads(data[8 : 8 + int.from_bytes(data[:8], "little")])
    return dict(header["__metadata__"]), loaded


def write(metadata: dict, tensors: dict, params=None, state=None) -> bytes:
    """A file of these tensors and metadata, with params/state (JSON values or text) and the checksum recomputed."""
    metadata = dict(metadata)
    for key, value in (("params", params), ("state", state)):
        if value is not None:
            metadata[key] = value if isinstance(value, str) else json.dumps(value)
    metadata["checksum"] = io._checksum(metadata, tensors)
    return safetensors.numpy.save(tensors, metadata)


def scalars(node, path=()):
    """Every (path, value) of a JSON tree whose value is a scalar, a path being the keys and indices to it."""
    if isinstance(node, dict):
        for key, value in node.items():
            yield from scalars(value, (*path, key))
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from scalars(value, (*path, i))
    else:
        yield path, node


def containers(node, path=()):
    """Every (path, dict) of a JSON tree: the places a key can be dropped."""
    if isinstance(node, dict):
        yield path, node
    for key, value in (node.items() if isinstance(node, dict) else enumerate(node) if isinstance(node, list) else ()):
        yield from containers(value, (*path, key))


def at(node, path):
    for key in path:
        node = node[key]
    return node


def replaced(value, rng, name):
    """A hostile replacement for a JSON scalar ``value`` at key ``name``."""
    names = sorted(io._REGISTRY)
    if isinstance(value, bool):
        options = [not value, 0, 1, None, "true"]
    elif isinstance(value, int):
        options = [0, -1, value + 1, value - 1, 2 * value, -value, "7", None, 1.5, [value]]
        if name not in WORK_PARAMS:
            options += list(HUGE)
    elif isinstance(value, float):
        options = [0.0, -1.0, -value, 2 * value, 1e300, {"$type": "float", "value": "nan"},
                   {"$type": "float", "value": "inf"}, "x", None]
    elif isinstance(value, str):
        options = ["", "x", value + "_", names[int(rng.integers(len(names)))], "cortexdev.cli.app",
                   "builtins.eval", "array", "learner", "<f4", "|O", "U1000000000", 1, None]
    else:
        options = [0, "x", [], {}, True]
    return copy.deepcopy(options[int(rng.integers(len(options)))])


def _named(metadata, rng):
    """(key, parsed JSON) of params or state, chosen at random."""
    key = ("params", "state")[int(rng.integers(2))]
    return key, json.loads(metadata[key])


def edit_metadata(metadata, tensors, rng):
    if rng.random() < 0.15:  # the class itself
        names = sorted(io._REGISTRY) + ["cortexdev.cli.app", "cortexdev.navigation.env.RoadEnv", "os.system"]
        return write({**metadata, "class": names[int(rng.integers(len(names)))]}, tensors)
    key, tree = _named(metadata, rng)
    if rng.random() < 0.2:  # drop a key
        places = [(path, node) for path, node in containers(tree) if node]
        if places:
            path, node = places[int(rng.integers(len(places)))]
            del node[list(node)[int(rng.integers(len(node)))]]
            return write(metadata, tensors, **{key: tree})
    found = list(scalars(tree))
    if not found:
        return write(metadata, tensors, **{key: [0]})
    path, value = found[int(rng.integers(len(found)))]
    name = next((step for step in reversed(path) if isinstance(step, str) and step not in ("items", "fields")), "")
    if path:
        at(tree, path[:-1])[path[-1]] = replaced(value, rng, name)
    else:
        tree = replaced(value, rng, name)
    return write(metadata, tensors, **{key: tree})


def _sized(metadata, rng, types):
    """(key, parsed JSON, its nodes of these ``$type``s) of params or state, at random among those that have such nodes."""
    keys = ["params", "state"]
    rng.shuffle(keys)
    for key in keys:
        tree = json.loads(metadata[key])
        nodes = [node for _, node in containers(tree) if node.get("$type") in types]
        if nodes:
            return key, tree, nodes
    return None, None, []


def edit_shape(metadata, tensors, rng):
    """One tensor one row or column short or long, transposed, flattened or of another dtype; its JSON node agrees."""
    key, tree, nodes = _sized(metadata, rng, ("array", "numpy_scalar"))
    if not nodes:
        return edit_metadata(metadata, tensors, rng)
    node = nodes[int(rng.integers(len(nodes)))]
    array = tensors[node["tensor"]]
    how = int(rng.integers(7))
    if how == 0 and array.ndim and len(array):
        array = array[:-1]
    elif how == 1 and array.ndim:
        array = np.concatenate([array, array[-1:] if len(array) else np.zeros((1, *array.shape[1:]), array.dtype)])
    elif how == 2 and array.ndim >= 2 and array.shape[-1]:
        array = array[..., :-1]
    elif how == 3 and array.ndim >= 2:
        array = array.T
    elif how == 4:
        array = array.reshape(-1)
    elif how == 5:
        array = np.zeros((0, *array.shape[1:]), array.dtype) if array.ndim else array.reshape(1)
    else:
        kinds = [np.float32, np.float64, np.int32, np.int64, np.uint8, np.bool_]
        array = array.astype(kinds[int(rng.integers(len(kinds)))])
    array = np.ascontiguousarray(array)
    tensors = {**tensors, node["tensor"]: array}
    node["shape"], node["dtype"] = list(array.shape), array.dtype.str
    return write(metadata, tensors, **{key: tree})


def edit_values(metadata, tensors, rng):
    """Some entries of one tensor set to extremes: negative, past every index, NaN, infinite."""
    names = sorted(name for name, array in tensors.items() if array.size)
    if not names:
        return edit_metadata(metadata, tensors, rng)
    name = names[int(rng.integers(len(names)))]
    array = tensors[name].copy()
    flat = array.reshape(-1)
    where = rng.integers(flat.size, size=int(rng.integers(1, 4)))
    if array.dtype.kind == "f":
        extremes = [np.nan, np.inf, -np.inf, 1e300, -1e300, 0.0, 1e-300]
    elif array.dtype.kind in "iu":
        info = np.iinfo(array.dtype)
        extremes = [info.min, info.max, -1, 0, 1, flat.size, 2**31, 10**6] if array.dtype.kind == "i" else [info.max, 0, 1]
        extremes = [v for v in extremes if info.min <= v <= info.max]
    else:
        extremes = [True, False]
    flat[where] = extremes[int(rng.integers(len(extremes)))]
    return write(metadata, {**tensors, name: array})


def edit_nesting(metadata, tensors, rng):
    """A value, or a whole entry, nested deeper than MAX_NESTING (up to 50 000 levels)."""
    depth = int(rng.choice([io.MAX_NESTING + 1, 500, 5000, 50_000]))
    key, tree = _named(metadata, rng)
    found = list(scalars(tree))
    marker = "\u2063nest\u2063"
    if found and rng.random() < 0.7:
        path, _ = found[int(rng.integers(len(found)))]
        if path:
            at(tree, path[:-1])[path[-1]] = marker
        else:
            tree = marker
        text = json.dumps(tree).replace(json.dumps(marker), "[" * depth + "1" + "]" * depth)
    else:
        opener, closer = ('{"a":', "}") if rng.random() < 0.5 else ("[", "]")
        text = opener * depth + json.dumps(tree) + closer * depth
    return write(metadata, tensors, **{key: text})


def edit_size(metadata, tensors, rng, data):
    """A huge size: in the safetensors header, in a JSON shape, or as an empty tensor of a huge width."""
    how = int(rng.integers(3))
    if how == 0:  # the header's own shape and offsets, not recomputed
        length = int.from_bytes(data[:8], "little")
        header = json.loads(data[8 : 8 + length])
        names = [name for name in header if name != "__metadata__"]
        if names:
            entry = header[names[int(rng.integers(len(names)))]]
            huge = int(rng.choice(HUGE[:2]))
            if rng.random() < 0.5:
                entry["shape"] = [huge] + entry["shape"][1:]
            else:
                entry["data_offsets"] = [entry["data_offsets"][0], huge]
            text = json.dumps(header).encode()
            text += b" " * (-len(text) % 8)
            return len(text).to_bytes(8, "little") + text + data[8 + length :]
    key, tree, nodes = _sized(metadata, rng, ("array", "object_array"))
    if not nodes:
        return edit_metadata(metadata, tensors, rng)
    node = nodes[int(rng.integers(len(nodes)))]
    huge = int(rng.choice(HUGE[:2]))
    if how == 1 or node["$type"] == "object_array" or node["tensor"] not in tensors:
        node["shape"] = [huge] + list(node["shape"])[1:]
        return write(metadata, tensors, **{key: tree})
    array = tensors[node["tensor"]]
    wide = (0, HUGE[0]) if array.ndim < 2 else (0, HUGE[0], *array.shape[2:])  # numpy's limit: bytes of the other axes < 2**63
    empty = np.zeros(wide, array.dtype)
    node["shape"], node["dtype"] = list(empty.shape), empty.dtype.str
    return write(metadata, {**tensors, node["tensor"]: empty}, **{key: tree})


def mutate(data: bytes, rng) -> tuple[str, bytes]:
    """One seeded variant of a saved file, and the name of its kind of mutation."""
    kind = ("truncate", "flip", "metadata", "metadata", "metadata", "shape", "shape", "values", "values", "nesting",
            "size")[int(rng.integers(11))]
    if kind == "truncate":
        return kind, data[: int(rng.integers(len(data)))]
    if kind == "flip":
        flipped = bytearray(data)
        for i in rng.integers(len(data), size=int(rng.integers(1, 4))):
            flipped[i] ^= int(rng.integers(1, 256))
        return kind, bytes(flipped)
    metadata, tensors = read(data)
    if kind == "metadata":
        return kind, edit_metadata(metadata, tensors, rng)
    if kind == "shape":
        return kind, edit_shape(metadata, tensors, rng)
    if kind == "values":
        return kind, edit_values(metadata, tensors, rng)
    if kind == "nesting":
        return kind, edit_nesting(metadata, tensors, rng)
    return kind, edit_size(metadata, tensors, rng, data)


# ------------------------------------------------------------------ the worker (a subprocess)
def work(manifest_path: str, results_path: str) -> None:
    """Load and use every variant of the manifest, writing '<index> <outcome> <detail>' a line, flushed."""
    faulthandler.enable()
    warnings.simplefilter("ignore")
    with open(manifest_path) as file:
        manifest = json.load(file)
    with open(results_path, "w", buffering=1) as out:
        for index, (path, learner) in enumerate(manifest):
            out.write(f"{index} started\n")
            try:
                model = io.load(path)
            except ValueError:
                outcome, detail = "refused", ""
            except BaseException as error:  # noqa: BLE001 - what the test is looking for
                outcome, detail = "load-raised", f"{type(error).__name__}: {error}"[:300]
            else:
                try:
                    LEARNERS[learner][1](model)
                except ValueError as error:
                    outcome, detail = "use-refused", f"{error}"[:300]
                except BaseException as error:  # noqa: BLE001
                    outcome, detail = "use-raised", f"{type(error).__name__}: {error}"[:300]
                else:
                    outcome, detail = "worked", ""
            out.write(f"{index} {outcome} {detail}".rstrip().replace("\n", " ") + "\n")


def _run_workers(batches, folder):
    """Run the worker on each batch (two at a time); {index: (outcome, detail)} and a list of failures."""
    env = {**os.environ, "OPENBLAS_NUM_THREADS": "1", "PYTHONFAULTHANDLER": "1"}
    outcomes, failures, running = {}, [], []
    pending = list(enumerate(batches))
    while pending or running:
        while pending and len(running) < 2:
            number, batch = pending.pop(0)
            manifest = os.path.join(folder, f"manifest_{number}.json")
            results = os.path.join(folder, f"results_{number}.txt")
            with open(manifest, "w") as file:
                json.dump([(path, learner) for _, path, learner, _ in batch], file)
            with open(os.path.join(folder, f"stderr_{number}.txt"), "wb") as errors:  # a file: a pipe could fill and block
                process = subprocess.Popen([sys.executable, __file__, manifest, results], env=env,
                                           stdout=subprocess.DEVNULL, stderr=errors)
            running.append((process, batch, results, time.monotonic()))
        time.sleep(0.05)
        for job in list(running):
            process, batch, results, started = job
            timed_out = time.monotonic() - started > WORKER_TIMEOUT
            if process.poll() is None and not timed_out:
                continue
            if timed_out:
                process.kill()
            process.wait()
            with open(results.replace("results_", "stderr_"), "rb") as errors:
                stderr = errors.read()
            running.remove(job)
            seen = {}
            with open(results) as file:
                for line in file:
                    index, outcome, *detail = line.rstrip("\n").split(" ", 2)
                    seen[int(index)] = (outcome, detail[0] if detail else "")
            for i, (number, path, learner, kind) in enumerate(batch):
                outcome, detail = seen.get(i, ("not-run", ""))
                if outcome == "started":
                    why = "timed out" if timed_out else f"the worker died (exit status {process.returncode})"
                    outcome, detail = "crashed", f"{why}: {stderr.decode(errors='replace')[-1500:]}"
                outcomes[number] = (outcome, detail)
                if outcome not in ("refused", "use-refused", "worked", "not-run"):
                    failures.append(f"variant {number} ({learner}, {kind}, {path}): {outcome} {detail}")
            if process.returncode != 0 and not any(o == "crashed" for o, _ in (outcomes[n] for n, *_ in batch)):
                failures.append(f"a worker exited with status {process.returncode}: {stderr.decode(errors='replace')[-1500:]}")
    return outcomes, failures


def fuzz(folder, per_learner: int, seed: int):
    """Make ``per_learner`` variants of each learner's file under ``folder``, run them, return the report."""
    start = time.monotonic()
    variants = []
    for l_index, (learner, (make, _)) in enumerate(LEARNERS.items()):
        original = os.path.join(folder, f"{l_index}.safetensors")
        io.save(make(), original)
        with open(original, "rb") as file:
            data = file.read()
        rng = np.random.default_rng([seed, l_index])
        for _ in range(per_learner):
            kind, mutated = mutate(data, rng)
            path = os.path.join(folder, f"v{len(variants)}.st")
            with open(path, "wb") as file:
                file.write(mutated)
            variants.append((len(variants), path, learner, kind))
    batches = [variants[i : i + BATCH] for i in range(0, len(variants), BATCH)]
    outcomes, failures = _run_workers(batches, folder)
    counts = collections.Counter(outcome for outcome, _ in outcomes.values())
    by_kind = collections.defaultdict(collections.Counter)
    for number, _, learner, kind in variants:
        by_kind[kind][outcomes[number][0]] += 1
    report = (f"{len(variants)} variants of {len(LEARNERS)} learners' files in {time.monotonic() - start:.0f} s: "
              f"{counts['worked']} loaded and worked, {counts['refused']} refused by load (ValueError), "
              f"{counts['use-refused']} loaded and refused at use (ValueError), "
              f"{len(variants) - counts['worked'] - counts['refused'] - counts['use-refused']} other\n"
              + "\n".join(f"  {kind}: {dict(c)}" for kind, c in sorted(by_kind.items())))
    return report, failures, counts


def _check(tmp_path, per_learner, seed):
    report, failures, counts = fuzz(str(tmp_path), per_learner, seed)
    print("\n" + report)
    assert not failures, report + "\n" + "\n".join(failures[:20])
    assert counts["worked"] and counts["refused"], report


def test_mutated_files_are_refused_or_work(tmp_path):
    _check(tmp_path, DEFAULT_PER_LEARNER, seed=0)


@pytest.mark.slow
def test_ten_thousand_mutated_files_are_refused_or_work(tmp_path):
    _check(tmp_path, SLOW_PER_LEARNER, seed=1)


if __name__ == "__main__":
    work(*sys.argv[1:3])
