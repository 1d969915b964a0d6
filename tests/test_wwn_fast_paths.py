"""The Where-What Network's fast paths against the plain arithmetic they replace (the same numbers, to rounding)."""

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter

from cortexdev.data import natural_images, paper_objects, where_what_stimuli
from cortexdev.pathway.pooled import PooledCoder, code_from_map, pooled_code, v1_map
from cortexdev.wwn import WhereWhatNetwork, kernels, recall
from cortexdev.wwn.network import _blur_operator


@pytest.fixture(scope="module")
def stimuli():
    objects, _, _ = paper_objects(with_masks=True)
    return where_what_stimuli(objects, natural_images("train"), n=300, rng=5)


@pytest.fixture(scope="module")
def trained(stimuli):
    return WhereWhatNetwork(n_types=5, neighbourhood_samples=100, random_state=0).partial_fit(*stimuli)


@pytest.mark.parametrize("side, sigma", [(40, 5.0), (13, 2.5), (28, 0.7)])
def test_the_blur_operator_is_the_gaussian_filter(side, sigma):
    images = np.random.default_rng(side).random((4, side, side)) * 4.0 - 2.0
    blur = _blur_operator(side, sigma)
    for image in images:
        np.testing.assert_allclose(blur @ image @ blur.T, gaussian_filter(image, sigma, mode="reflect"), rtol=0, atol=1e-13)
    assert not blur.flags.writeable


@pytest.mark.parametrize("center, normalize", [(True, True), (True, False), (False, True), (False, False)])
def test_training_v2_cosines_from_the_windows_equal_the_in_place_ones(center, normalize):
    """v2_bottom_up_of_windows (training) against v2_bottom_up (read in place, float64), flat windows included."""
    rng = np.random.default_rng(1)
    size, depth = 7, 3
    image = rng.random((16, 16))
    image[:8, :8] = 0.25  # a flat corner: its windows have no contrast
    n_pos = 16 - size + 1
    W = rng.standard_normal((n_pos * n_pos * depth, size * size))
    W[5] = 0.0  # a neuron without weights answers 0
    w_norm = np.linalg.norm(W, axis=1)
    reference = np.empty((1, len(W)))
    kernels.v2_bottom_up(image[None], W, w_norm, size, depth, center, reference)
    windows, x_norms, out = np.empty((n_pos * n_pos, size * size)), np.empty(n_pos * n_pos), np.empty(len(W))
    kernels.windows_of(image, size, center, normalize, windows)
    kernels.window_norms(windows, x_norms)
    kernels.v2_bottom_up_of_windows(W, w_norm, windows, x_norms, depth, out)
    contrast = x_norms[np.arange(len(W)) // depth] > 1e-6  # a flat window's in-place norm is rounding
    np.testing.assert_allclose(out[contrast], reference[0][contrast], rtol=0, atol=1e-12)
    if center:
        assert np.all(out[~contrast] == 0.0) and (~contrast).sum() >= depth
    assert out[5] == 0.0


def test_the_pooled_code_in_float32_products_is_the_float64_code_to_1e_6():
    fields, p, cell_of, cells, contrast = PooledCoder(window_size=21).kernel_arguments()
    X = np.random.default_rng(2).random((5, 21, 21))
    X /= X.max(axis=(1, 2), keepdims=True)
    out64, out32 = np.zeros((5, cells**2 * fields.shape[1])), np.zeros((5, cells**2 * fields.shape[1]))
    pooled_code(X, fields, p, cell_of, cells, contrast, out64)
    pooled_code(X, fields.astype(np.float32), p, cell_of, cells, contrast, out32)
    assert out64.max() > 1.0
    np.testing.assert_allclose(out32, out64, rtol=0, atol=1e-5 * out64.max())


def test_a_window_s_code_from_the_image_s_v1_map_is_its_attended_code():
    """code_from_map (the search's codes, from one V1 map of the image) against attended_code (the window alone)."""
    v1 = PooledCoder(window_size=21).kernel_arguments()
    fields, p = np.column_stack([v1[0], v1[0].mean(axis=1)]), v1[1]  # the fields and their mean
    rng = np.random.default_rng(4)
    image = rng.random((40, 40)) * 0.7 - 0.2
    image[:12, :12] = 0.4  # flat patches, and a flat window
    side = 40 - p + 1
    patches, dots, energy = np.zeros((side**2, p * p)), np.zeros((side**2, fields.shape[1])), np.zeros(side**2)
    v1_map(image, fields, p, patches, dots, energy)
    window, expected, out = np.zeros((1, 21, 21)), np.zeros((1, 1152)), np.zeros((1, 1152))
    for r, c in ((0, 0), (3, 17), (19, 19), (10, 2), (0, 1)):
        kernels.attended_code(image, r, c, 21, v1, window, expected)
        code_from_map(image, dots, energy, r, c, 21, v1, out)
        np.testing.assert_allclose(out, expected, rtol=0, atol=1e-12)
    flat = np.full((40, 40), 0.3)
    v1_map(flat, fields, p, patches, dots, energy)
    code_from_map(flat, dots, energy, 4, 4, 21, v1, out)
    assert not out.any()


@pytest.mark.parametrize("search", [1, 8])
def test_predict_with_the_block_s_first_it_cosines_answers_as_sample_by_sample(trained, stimuli, search):
    """recall.predict (first-iteration IT cosines for the block) against _test_sample alone (each window coded
    on the spot), in the three attention modes, V2's winner alone or IT's search among 8 places."""
    net = trained
    net.set_params(it_search=search)
    X, P, T = (a[:120] for a in stimuli)
    images = net._check_images(X)
    areas = tuple(layer.area() for layer in net._areas())
    candidates = tuple(net._candidates(layer) for layer in net._areas())
    wiring = net._wiring()
    bottom = net.v2_bottom_up(images)
    given = {"free": (np.full(120, -1), np.full(120, -1)), "where": (P[:, 0] * net.n_positions + P[:, 1], np.full(120, -1)),
             "what": (np.full(120, -1), T.astype(np.int64))}
    for mode, (gp, gt) in given.items():
        prediction = net.predict(X, **({"positions": P} if mode == "where" else {"types": T} if mode == "what" else {}))
        work = recall.test_work(areas, wiring, wiring.v1[0].astype(np.float32))
        none, nothing = np.full(search, -1), np.zeros((search, net.it_.n_neurons))
        neurons = np.flatnonzero(candidates[2])
        it32 = (net.it_.bottom_up_[neurons].astype(np.float32), neurons)
        alone = np.array([recall._test_sample(bottom[s], images[s], gp[s], gt[s], areas, candidates, wiring, work, none,
                                               nothing, it32) for s in range(120)])
        np.testing.assert_array_equal(prediction.v2_winners, alone[:, 0], err_msg=mode)
        np.testing.assert_array_equal(prediction.types, alone[:, 2], err_msg=mode)
        np.testing.assert_array_equal(prediction.positions[:, 0] * net.n_positions + prediction.positions[:, 1],
                                      alone[:, 1], err_msg=mode)
    net.set_params(it_search=1)


def test_candidate_cosines_are_the_float64_cosines_of_the_chosen_neurons_and_zero_elsewhere():
    rng = np.random.default_rng(7)
    W = rng.standard_normal((30, 40))
    x = rng.standard_normal(40)
    neurons = np.array([0, 3, 4, 17, 29])
    out = np.full(30, 5.0)
    kernels.candidate_cosines32((W[neurons].astype(np.float32), neurons), np.linalg.norm(W, axis=1), x, out)
    reference = W @ x / np.linalg.norm(W, axis=1) / np.linalg.norm(x)
    np.testing.assert_allclose(out[neurons], reference[neurons], rtol=0, atol=1e-6)
    assert np.all(np.delete(out, neurons) == 0.0)


def test_it_neurons_that_never_fired_are_not_read_at_test_time(stimuli):
    """IT is a capacity: the weights of its unfired neurons, which cannot win, change no answer (and cost nothing)."""
    net = WhereWhatNetwork(n_types=5, it_grid=(40, 40), neighbourhood_samples=100, random_state=0).partial_fit(*stimuli)
    fired = net.it_.ages_.ravel() > 1
    assert 0 < fired.sum() < 200  # five fixed objects recruit few of the 1 600
    X = stimuli[0][:60]
    before = net.respond(X)
    net.it_.bottom_up_[~fired] = np.random.default_rng(3).random(((~fired).sum(), net.it_.n_inputs))
    after = net.respond(X)
    for field in ("positions", "types", "v2_winners", "tm", "pm"):
        np.testing.assert_array_equal(getattr(after, field), getattr(before, field), err_msg=field)
    np.testing.assert_array_equal(after.it[:, fired], before.it[:, fired])
