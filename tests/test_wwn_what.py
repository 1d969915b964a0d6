"""IT ("what") reading the pooled V1 code of the attended window, with a population read-out (issue 17)."""

import numpy as np
import pytest

from cortexdev import io
from cortexdev.data import natural_images, paper_objects, where_what_stimuli
from cortexdev.data.fashion import FASHION_MNIST_DIR
from cortexdev.pathway.pooled import PooledCoder
from cortexdev.wwn import WhereWhatNetwork, kernels
from cortexdev.wwn.network import _v1_constants


@pytest.fixture(scope="module")
def stimuli():
    objects, _, _ = paper_objects(with_masks=True)
    return where_what_stimuli(objects, natural_images("train"), n=300, rng=3)


@pytest.fixture(scope="module")
def pooled(stimuli):
    return WhereWhatNetwork(n_types=5, neighbourhood_samples=100, random_state=0).partial_fit(*stimuli)


def test_the_attended_code_is_the_pooled_coders_code_of_the_window_at_unit_length():
    rng = np.random.default_rng(0)
    image = rng.random((40, 40)) * 3.0 - 1.0
    window, out = np.zeros((1, 21, 21)), np.zeros((1, 1152))
    for r, c in ((0, 0), (7, 12), (19, 19)):
        kernels.attended_code(image, r, c, 21, _v1_constants(21), window, out)
        reference = PooledCoder(window_size=21).transform(image[None, r : r + 21, c : c + 21])[0]
        np.testing.assert_allclose(out[0], reference / np.linalg.norm(reference), rtol=0, atol=1e-12)
    flat = np.full((40, 40), 0.3)
    kernels.attended_code(flat, 5, 5, 21, _v1_constants(21), window, out)
    assert not out.any()  # no contrast, no code


def test_tm_reads_the_top_k_population_of_it(pooled, stimuli):
    """TM's answer is the cosine of each TM neuron with IT's k best responses (Python reference)."""
    X = stimuli[0][:40]
    net = pooled
    fired = net.it_.ages_ > 1
    W = net.tm_.bottom_up_
    for k in (1, 3, 5):
        net.set_params(it_k=k)
        response = net.respond(X)
        for t in range(len(X)):
            pre = np.where(fired, response.it[t], -np.inf)
            top = np.argsort(-pre, kind="stable")[: min(k, fired.sum())]
            y = np.zeros(net.it_.n_neurons)
            y[top] = response.it[t, top]
            expected = W @ y / (np.linalg.norm(W, axis=1) * np.linalg.norm(y))
            np.testing.assert_allclose(response.tm[t], expected, rtol=0, atol=1e-12)
            assert response.types[t] == np.argmax(expected)
    net.set_params(it_k=5)


def test_recruitment_by_match_gives_a_class_several_it_neurons(stimuli):
    """Off, IT holds one neuron per type; on, more, each still serving one type alone."""
    counts = {}
    for below in (0.0, 0.99):
        net = WhereWhatNetwork(n_types=5, neighbourhood_samples=100, it_recruit_below=below, random_state=0,
                               v2_shared=False, pulvinar_radius=1)  # V2's winner wanders, so IT's code varies
        net.partial_fit(*stimuli)
        fired = net.it_.ages_ > 1
        counts[below] = int(fired.sum())
        served = net.it_class_counts_[fired] > 0
        np.testing.assert_array_equal(served.sum(axis=1), 1)
        assert served.any(axis=0).all()
    assert counts[0.0] == 5
    assert counts[0.99] > 5


def test_a_network_saved_before_the_v1_input_loads_as_it_was(stimuli, save_without_params):
    X, P, T = stimuli
    old = WhereWhatNetwork(n_types=5, neighbourhood_samples=100, it_input="v2", it_k=1, it_recruit_below=0.0,
                           random_state=0).partial_fit(X[:150], P[:150], T[:150])
    loaded = io.load(save_without_params(old, ["it_input", "it_k", "it_recruit_below"]))
    assert (loaded.it_input, loaded.it_k, loaded.it_recruit_below) == ("v2", 1, 0.0)
    assert loaded.it_.n_inputs == loaded.v2_.n_neurons
    for kwargs in ({}, {"types": T}):
        a, b = loaded.predict(X, **kwargs), old.predict(X, **kwargs)
        np.testing.assert_array_equal(a.types, b.types)
        np.testing.assert_array_equal(a.positions, b.positions)


@pytest.mark.parametrize("params", [{"it_input": "pixels"}, {"it_k": 0}, {"it_k": 2.5}, {"it_recruit_below": 1.5},
                                    {"object_size": 4, "input_size": 10}])
def test_bad_it_parameters_are_refused_before_anything_is_built(stimuli, params):
    X, P, T = stimuli
    net = WhereWhatNetwork(n_types=5, random_state=0, **params)
    with pytest.raises(ValueError, match="it_|object_size"):
        net.partial_fit(X[:2], P[:2], T[:2])
    assert not hasattr(net, "v2_")


def test_it_reads_v1_not_v2_and_the_network_still_learns(pooled, stimuli, tmp_path):
    net = pooled
    assert net.it_.n_inputs == 1152 != net.v2_.n_neurons
    X, P, T = stimuli
    assert np.mean(net.predict(X, positions=P).types == T) > 0.9
    io.save(net, tmp_path / "net.safetensors")
    loaded = io.load(tmp_path / "net.safetensors")
    np.testing.assert_array_equal(loaded.predict(X).types, net.predict(X).types)


@pytest.mark.skipif(not FASHION_MNIST_DIR.is_dir(), reason="Debian package dataset-fashion-mnist is not installed")
def test_fashion_objects_take_the_instances_asked_for():
    """``Config.instances``: training instances per class, distinct items; the test split keeps its 50 a class."""
    from cortexdev.experiments.wwn import load_objects

    objects, masks, names = load_objects("fashion-mnist", seed=3, instances=7)
    assert len(objects) == len(names) == 10 and all(o.shape == (7, 21, 21) for o in objects)
    assert all(len(np.unique(o.reshape(7, -1), axis=0)) == 7 for o in objects)
    again, _, _ = load_objects("fashion-mnist", seed=3, instances=7)
    assert all(np.array_equal(a, b) for a, b in zip(objects, again))
    test, _, _ = load_objects("fashion-mnist", seed=3, split="test", instances=7)
    assert all(t.shape == (50, 21, 21) for t in test)
    for bad in (0, 6001, 2.5, True):
        with pytest.raises(ValueError, match="instances must be an integer in \\[1, 6000\\]"):
            load_objects("fashion-mnist", instances=bad)


def test_the_cli_refuses_instances_outside_the_training_split():
    from typer.testing import CliRunner

    from cortexdev.cli import app

    for value in ("0", "6001"):
        result = CliRunner().invoke(app, ["wwn", "--objects", "fashion-mnist", "--instances", value, "--epochs", "1"])
        assert result.exit_code != 0 and "instances" in result.output
