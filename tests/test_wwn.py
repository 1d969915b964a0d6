import json

import numpy as np
import pytest
from numpy.lib.stride_tricks import sliding_window_view
from scipy.ndimage import gaussian_filter
from typer.testing import CliRunner

from cortexdev import io
from cortexdev.cli import app
from cortexdev.data import natural_images, paper_objects, where_what_stimuli
from cortexdev.data.fashion import FASHION_MNIST_DIR, fashion_mnist
from cortexdev.wwn import WhereWhatNetwork
from cortexdev.wwn.network import SURROUND_DEFAULT
from cortexdev.wwn.figures import class_statistics

PER_NEURON = dict(v2_shared=False, pulvinar_radius=1, it_search=1)
"""The dissertation's V2: a template per neuron, learned in Eq. 5.1's 3 x 3 pulvinar window."""


@pytest.fixture(scope="module")
def paper():
    objects, masks, names = paper_objects(with_masks=True)
    return objects, masks, names


@pytest.fixture(scope="module")
def garments():
    """Five objects that look alike: the first test item of Fashion-MNIST classes 0-4, at 21 x 21."""
    from skimage.transform import resize

    images, labels = fashion_mnist(split="test")
    items = np.array([images[np.flatnonzero(labels == c)[0]] for c in range(5)], dtype=np.float64) / 255.0
    return resize(items, (5, 21, 21), anti_aliasing=True)


def _two_epochs(objects, **params):
    """Two epochs of the paper task (§5.8), tested on held-out backgrounds."""
    net = WhereWhatNetwork(n_types=5, random_state=0, **params)
    for epoch in range(2):
        net.partial_fit(*where_what_stimuli(objects, natural_images("train"), rng=epoch))
    return net, where_what_stimuli(objects, natural_images("test"), rng=99)


@pytest.fixture(scope="module")
def trained(paper):
    """The defaults, two epochs of the paper task, tested on held-out backgrounds."""
    return _two_epochs(paper[0])


@pytest.fixture(scope="module")
def trained_per_neuron(paper):
    """The dissertation's V2 (:data:`PER_NEURON`), two epochs of the paper task."""
    return _two_epochs(paper[0], **PER_NEURON)


# --------------------------------------------------------------- stimuli
def test_stimuli_cover_every_pair_and_paste_the_object(paper):
    objects, masks, _ = paper
    X, P, T = where_what_stimuli(objects, natural_images("train"), rng=0)
    assert X.shape == (2000, 40, 40) and P.shape == (2000, 2) and T.shape == (2000,)
    pairs = {(t, r, c) for t, (r, c) in zip(T, P)}
    assert len(pairs) == 2000  # every (type, position) once: one epoch
    for i in range(0, 2000, 97):
        r, c = P[i]
        np.testing.assert_array_equal(X[i, r : r + 21, c : c + 21], objects[T[i]])
    Xm, Pm, Tm = where_what_stimuli(objects, natural_images("train"), masks=masks, n=50, rng=1)
    for i in range(50):
        r, c = Pm[i]
        window = Xm[i, r : r + 21, c : c + 21]
        np.testing.assert_array_equal(window[masks[Tm[i]]], objects[Tm[i]][masks[Tm[i]]])
        assert not np.array_equal(window[~masks[Tm[i]]], objects[Tm[i]][~masks[Tm[i]]])


def test_stimuli_are_seeded_and_validated(paper):
    objects = paper[0]
    a = where_what_stimuli(objects, natural_images("train"), n=10, rng=3)
    b = where_what_stimuli(objects, natural_images("train"), n=10, rng=3)
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    with pytest.raises(ValueError, match="same size"):
        where_what_stimuli([np.ones((21, 21)), np.ones((20, 20))], natural_images("train"))
    with pytest.raises(ValueError, match="at least 40"):
        where_what_stimuli(objects, [np.ones((30, 30))])


def test_stimuli_name_each_background_photograph_without_changing_the_draws(paper):
    objects = paper[0]
    flat = [np.full((50, 60), v) for v in (0.1, 0.5, 0.9)]
    X, P, T, sources = where_what_stimuli(objects, flat, n=200, rng=4, return_backgrounds=True)
    for x, y in zip((X, P, T), where_what_stimuli(objects, flat, n=200, rng=4)):
        np.testing.assert_array_equal(x, y)
    assert sources.dtype == np.int64 and set(np.unique(sources)) == {0, 1, 2}
    outside = np.ones(X.shape, dtype=bool)
    for i, (r, c) in enumerate(P):
        outside[i, r : r + 21, c : c + 21] = False
    # Every pixel outside the pasted square is its own photograph's grey.
    np.testing.assert_array_equal(np.where(outside, X, np.nan)[outside], np.repeat(np.array([0.1, 0.5, 0.9])[sources], outside.reshape(200, -1).sum(1)))


# ------------------------------------------------------------ the network
def surround(image, sigma=SURROUND_DEFAULT):
    """The centre-surround stage written out: the image minus its Gaussian blur (reflected borders)."""
    return image - gaussian_filter(image, sigma, mode="reflect")


def test_v2_bottom_up_equals_a_naive_per_neuron_cosine(trained):
    net, (X, _, _) = trained
    b = net.v2_bottom_up(X[:3])
    W = net.v2_.bottom_up_
    for s in range(3):
        win = sliding_window_view(surround(X[s]), (21, 21)).reshape(400, 441)
        win = win - win.mean(axis=1, keepdims=True)
        naive = [W[i] @ win[i // 3] / (np.linalg.norm(W[i]) * np.linalg.norm(win[i // 3])) for i in range(1200)]
        np.testing.assert_allclose(b[s], naive, atol=1e-5)  # the batched products run in float32
    # Batches are processed in chunks; the chunk size changes the result only by float32 rounding.
    np.testing.assert_allclose(net.v2_bottom_up(X[:600], chunk=7), net.v2_bottom_up(X[:600]), atol=1e-6)
    whole = net.predict(X[:600])
    for start in (0, 256, 512):
        part = net.predict(X[start : start + 40])
        np.testing.assert_array_equal(part.v2_winners, whole.v2_winners[start : start + 40])
    with pytest.raises(ValueError, match="chunk"):
        net.v2_bottom_up(X[:3], chunk=0)


@pytest.mark.parametrize("normalize", [True, False])
def test_a_first_update_stores_the_centred_window_scaled_by_the_response(paper, normalize):
    """Eq. 5.7 at age 1 (Phi = 1): the winner's weights become y x, x its (centred, optionally unit) window."""
    X, P, T = where_what_stimuli(paper[0], natural_images("train"), n=1, rng=4)
    net = WhereWhatNetwork(n_iterations=1, neighbourhood_samples=0, normalize_windows=normalize, random_state=0, **PER_NEURON)
    net.partial_fit(X, P, T)
    fired = np.flatnonzero(net.v2_.ages_ > 1)
    assert len(fired) == 1  # top-1, no neighbours
    i = fired[0]
    r, c = divmod(i // 3, 20)
    assert abs(r - P[0, 0]) <= 1 and abs(c - P[0, 1]) <= 1  # inside the pulvinar window (Eq. 5.1)
    x = surround(X[0])[r : r + 21, c : c + 21].ravel()
    x = x - x.mean()
    if normalize:
        x = x / np.linalg.norm(x)
    w = net.v2_.bottom_up_[i]
    y = np.linalg.norm(w) / np.linalg.norm(x)
    assert 0.75 <= y <= 1.0  # the post-response under the pulvinar: 0.25 * mixed + 0.75
    np.testing.assert_allclose(w, y * x, rtol=1e-10, atol=1e-12)


def test_an_idle_neuron_is_recruited_anew(paper):
    """recruit_below: an idle V2 neuron of the pulvinar window wins a poorly matched pair and starts anew."""
    objects = paper[0]
    X, P, T = where_what_stimuli(objects, natural_images("train"), n=60, rng=6)
    params = dict(n_iterations=1, neighbourhood_samples=30, random_state=0, **PER_NEURON)
    net = WhereWhatNetwork(recruit_below=0.0, **params).partial_fit(X[:50], P[:50], T[:50])
    assert net.v2_last_fired_.max() == 49 and net.v2_last_fired_.min() == -1  # when each neuron last fired
    # Recruitment off, or nobody idle: the same network.
    never = WhereWhatNetwork(recruit_below=1.0, idle_samples=10**9, **params).partial_fit(X[:50], P[:50], T[:50])
    np.testing.assert_array_equal(never.v2_.bottom_up_, net.v2_.bottom_up_)
    # Everybody idle, every match poor: the stimulus's winner is reborn.
    net.set_params(recruit_below=1.0, idle_samples=0)
    net.v2_last_fired_[:] = -(10**6)
    wp_before = net.pp_.bottom_up_.copy()
    net.partial_fit(X[50:51], P[50:51], T[50:51])
    winner = int(np.argmax(net.v2_last_fired_))
    r, c = divmod(winner // 3, 20)
    assert abs(r - P[50, 0]) <= 1 and abs(c - P[50, 1]) <= 1  # inside the pulvinar window
    assert net.v2_.ages_[winner] == 2  # age 1 again, then this one update
    x = surround(X[50])[r : r + 21, c : c + 21].ravel()
    w = net.v2_.bottom_up_[winner]
    assert np.dot(w, x - x.mean()) / (np.linalg.norm(w) * np.linalg.norm(x - x.mean())) == pytest.approx(1.0)  # a copy
    # Its old synapses onto PP are gone; only the PP winner of this presentation learned it.
    learned = np.flatnonzero(net.pp_.bottom_up_[:, winner])
    assert len(learned) == 1 and wp_before[learned[0], winner] != net.pp_.bottom_up_[learned[0], winner]
    # A network saved before recruitment existed (no v2_last_fired_) keeps learning, nobody idle yet.
    del never.v2_last_fired_
    never.partial_fit(X[50:], P[50:], T[50:])
    assert never.v2_last_fired_.min() == 49 and never.v2_last_fired_.max() == 59
    with pytest.raises(ValueError, match="recruit_below"):
        WhereWhatNetwork(recruit_below=1.5).partial_fit(X[:1], P[:1], T[:1])
    with pytest.raises(ValueError, match="idle_samples"):
        WhereWhatNetwork(idle_samples=-1).partial_fit(X[:1], P[:1], T[:1])


def test_premotor_recruitment_gives_each_new_position_its_own_pp_neuron(paper):
    """premotor_recruit_below: while unfired PP/IT neurons are left, no winner takes a position or type it does not stand for."""
    X, P, T = where_what_stimuli(paper[0], natural_images("train"), rng=9)
    _, first = np.unique(P[:, 0] * 20 + P[:, 1], return_index=True)
    keep = np.sort(first)[:300]  # 300 stimuli at 300 different positions: fewer than the 400 PP neurons
    X, P, T = X[keep], P[keep], T[keep]
    params = dict(neighbourhood_samples=100, random_state=0, **PER_NEURON)
    on = WhereWhatNetwork(premotor_recruit_below=0.5, **params).partial_fit(X, P, T)
    off = WhereWhatNetwork(premotor_recruit_below=0.0, **params).partial_fit(X, P, T)
    served_on = (on.pp_class_counts_ > 0).sum(axis=1)
    served_off = (off.pp_class_counts_ > 0).sum(axis=1)
    assert served_on.max() == 1 and (served_on == 1).sum() == 300  # one PP neuron per position
    assert served_off.max() > 1  # without it, PP neurons take neighbouring positions
    assert (on.it_class_counts_ > 0).sum(axis=1).max() == 1  # and IT neurons each one type
    with pytest.raises(ValueError, match="premotor_recruit_below"):
        WhereWhatNetwork(premotor_recruit_below=-0.1).partial_fit(X[:1], P[:1], T[:1])


def test_the_centre_surround_stage_is_a_preprocessing_of_the_images(paper):
    """surround_sigma: V2 sees each image minus its Gaussian blur; the stimuli figures still add up the raw images."""
    X, P, T = where_what_stimuli(paper[0], natural_images("train"), n=300, rng=8)
    params = dict(neighbourhood_samples=150, it_input="v2", random_state=0)  # it_input="pooled" codes the raw image
    net = WhereWhatNetwork(surround_sigma=2.5, **params).partial_fit(X, P, T)
    filtered = np.stack([surround(x, 2.5) for x in X])
    ref = WhereWhatNetwork(surround_sigma=0.0, **params).partial_fit(filtered, P, T)
    for name in ("v2_", "pp_", "it_", "pm_", "tm_"):
        np.testing.assert_allclose(getattr(net, name).bottom_up_, getattr(ref, name).bottom_up_, atol=1e-12)
    np.testing.assert_array_equal(net.predict(X[:50]).types, ref.predict(filtered[:50]).types)
    np.testing.assert_array_equal(net.predict(X[:50]).positions, ref.predict(filtered[:50]).positions)
    # Response-weighted raw stimuli (in [0, 1]) cannot go negative; the filtered ones do.
    assert net.v2_crs_.min() >= 0.0 and ref.v2_crs_.min() < 0.0
    # A network keeps the width it was trained with; one saved before the stage existed has none.
    net.set_params(surround_sigma=5.0)
    np.testing.assert_array_equal(net.predict(X[:50]).types, ref.predict(filtered[:50]).types)
    old = WhereWhatNetwork(surround_sigma=0.0, **params).partial_fit(X, P, T)
    before = old.predict(X[:50])
    del old.surround_sigma_
    old.set_params(surround_sigma=3.0)
    np.testing.assert_array_equal(old.predict(X[:50]).positions, before.positions)
    old.partial_fit(X[:5], P[:5], T[:5])
    assert old.surround_sigma_ == 0.0
    for bad in (-1.0, float("nan"), float("inf"), "3", True):
        fresh = WhereWhatNetwork(surround_sigma=bad)
        with pytest.raises(ValueError, match="surround_sigma"):
            fresh.partial_fit(X[:1], P[:1], T[:1])
        assert not hasattr(fresh, "v2_")

def test_the_type_gate_marks_the_window_neurons_of_the_imposed_type():
    """type_gate's kernel against a written-out share: IT weight from neurons of the imposed type over all IT weight."""
    from cortexdev.wwn.kernels import type_gate_candidates as _type_gate

    rng = np.random.default_rng(0)
    n2, npp, nit = 12, 3, 4
    T2 = rng.random((n2, npp + nit)) * (rng.random((n2, npp + nit)) < 0.6)
    T2[5, npp:] = 0.0  # served no type yet
    ages2 = rng.integers(2, 9, n2)
    ages2[7] = 1  # never fired
    it_top_down = np.array([1.0, 0.0, 0.6, 0.9])  # IT's top-down pre-response to the imposed TM
    ages_it = np.array([5, 3, 4, 1])  # IT neuron 3 never fired: it stands for nothing yet
    pulvinar = np.zeros(n2, dtype=bool)
    pulvinar[2:10] = True
    for share in (0.3, 0.5, 0.8):
        own, gated = np.empty(nit), np.empty(n2, dtype=bool)
        found = _type_gate(T2, ages2, npp, it_top_down, ages_it, pulvinar, share, own, gated)
        weight = np.where(ages_it > 1, it_top_down, 0.0)
        total, mine = T2[:, npp:].sum(axis=1), T2[:, npp:] @ weight
        expected = pulvinar & ((ages2 <= 1) | (total == 0) | (mine >= share * total))
        np.testing.assert_array_equal(gated, expected)
        assert found == expected.any() and gated[5] and gated[7]
    none = np.zeros(n2, dtype=bool)
    assert not _type_gate(T2, ages2, npp, it_top_down, ages_it, none, 0.5, own, gated) and not gated.any()


@pytest.mark.skipif(not FASHION_MNIST_DIR.is_dir(), reason="Debian package dataset-fashion-mnist is not installed")
def test_the_type_gate_keeps_alike_objects_apart_in_v2(garments):
    """With the gate, a V2 neuron that wins test images wins them for one garment, and an IT reading V2 names the
    garments better (an IT reading V1, ``it_input="pooled"``, names them without V2's help)."""
    X, P, T = where_what_stimuli(garments, natural_images("train"), rng=0)
    test = where_what_stimuli(garments, natural_images("test"), rng=99)
    recognition, shared = {}, {}
    for gate in (0.0, 0.5):
        net = WhereWhatNetwork(type_gate=gate, it_input="v2", random_state=0, **PER_NEURON)
        for _ in range(3):
            net.partial_fit(X, P, T)
        recognition[gate] = net.evaluate(*test)["free"]["recognition"]
        winners = net.predict(test[0]).v2_winners
        pairs = np.unique(np.column_stack([winners, test[2]]), axis=0)
        types_won = np.bincount(pairs[:, 0], minlength=net.v2_.n_neurons)
        shared[gate] = np.mean(types_won[winners] > 1)  # test images won by a neuron that wins two garments or more
    assert shared[0.5] < shared[0.0] / 3
    assert recognition[0.5] > recognition[0.0] + 0.02


def test_pp_feedback_gain_scales_pp_in_v2s_top_down_input(paper):
    """pp_feedback_gain: at 0, PM imposed cannot reach V2 (position given = free viewing); a network keeps its gain."""
    X, P, T = where_what_stimuli(paper[0], natural_images("train"), n=400, rng=3)
    params = dict(neighbourhood_samples=200, random_state=0, **PER_NEURON)
    deaf = WhereWhatNetwork(pp_feedback_gain=0.0, **params).partial_fit(X, P, T)
    assert not deaf.v2_.top_down_[deaf.v2_.ages_ > 1, : deaf.pp_.n_neurons].any()  # V2 never heard PP
    free, given = deaf.predict(X), deaf.predict(X, positions=P[::-1].copy())
    np.testing.assert_array_equal(free.v2_winners, given.v2_winners)
    np.testing.assert_array_equal(free.types, given.types)
    net = WhereWhatNetwork(pp_feedback_gain=1.0, **params).partial_fit(X, P, T)
    wrong = net.predict(X, positions=P[::-1].copy())
    assert np.mean(wrong.v2_winners != net.predict(X).v2_winners) > 0.01  # at full gain a wrong position moves V2 (2.75 %)
    net.set_params(pp_feedback_gain=0.3)  # a network keeps the gain it was trained with
    np.testing.assert_array_equal(net.predict(X, positions=P[::-1].copy()).v2_winners, wrong.v2_winners)
    del net.pp_feedback_gain_  # saved before the gain existed: full gain
    np.testing.assert_array_equal(net.predict(X, positions=P[::-1].copy()).v2_winners, wrong.v2_winners)
    for name, bad in (("pp_feedback_gain", 1.5), ("type_gate", -0.1), ("type_gate", "0.5")):
        fresh = WhereWhatNetwork(**{name: bad})
        with pytest.raises(ValueError, match=name):
            fresh.partial_fit(X[:1], P[:1], T[:1])
        assert not hasattr(fresh, "v2_")


def test_a_network_saved_before_the_gate_and_the_gain_loads_as_it_was(paper, save_without_params):
    """A file without type_gate and pp_feedback_gain loads with the values it was trained with (off, full gain)."""
    X, P, T = where_what_stimuli(paper[0], natural_images("train"), n=200, rng=4)
    old = WhereWhatNetwork(type_gate=0.0, pp_feedback_gain=1.0, neighbourhood_samples=100, random_state=0).partial_fit(X, P, T)
    del old.pp_feedback_gain_
    loaded = io.load(save_without_params(old, ["type_gate", "pp_feedback_gain"]))
    assert (loaded.type_gate, loaded.pp_feedback_gain) == (0.0, 1.0)
    for kwargs in ({}, {"positions": P}):
        np.testing.assert_array_equal(loaded.predict(X, **kwargs).types, old.predict(X, **kwargs).types)


def test_learns_where_and_what_on_held_out_backgrounds(trained):
    net, test = trained
    scores = net.evaluate(*test)
    # Two epochs on the paper task; chance is 20 % and ~10 px. The defaults (shared templates learned on centred
    # windows) find the object within a pixel: 0.69 px here, the per-neuron network below 1.5 px.
    assert scores["free"]["recognition"] > 0.9
    assert scores["free"]["position_error_px"] < 1.0
    assert scores["position_given"]["recognition"] >= scores["free"]["recognition"] - 0.01
    assert scores["type_given"]["position_error_px"] < 1.0


def test_top_down_attention_helps_the_dissertations_network(trained_per_neuron):
    """§5.8 on the per-neuron V2: imposing the position helps recognition, imposing the type helps localisation."""
    net, test = trained_per_neuron
    scores = net.evaluate(*test)
    assert scores["free"]["recognition"] > 0.7
    assert scores["free"]["position_error_px"] < 4.0
    assert scores["position_given"]["recognition"] >= scores["free"]["recognition"]
    assert scores["type_given"]["position_error_px"] <= scores["free"]["position_error_px"]
    # PM reads where the attended V2 neuron sits: within a pixel of it in nearly every image.
    pred = net.predict(test[0][:400])
    attended = np.column_stack(np.divmod(pred.v2_winners // net.v2_depth, net.n_positions))
    assert np.mean(np.abs(attended - pred.positions).max(axis=1) <= 1) > 0.9


def test_motor_areas_are_class_pure(trained):
    net, _ = trained
    _, entropy_it = class_statistics(net.it_class_counts_)
    _, entropy_pp = class_statistics(net.pp_class_counts_)
    assert np.nanmedian(entropy_it) < 0.2
    assert np.nanmedian(entropy_pp) < 0.3
    label, _ = class_statistics(np.array([[3, 0], [0, 0], [1, 1]]))
    np.testing.assert_array_equal(label, [0, -1, 0])


def test_same_seed_same_network_and_fit_resets(paper):
    objects = paper[0]
    X, P, T = where_what_stimuli(objects, natural_images("train"), n=300, rng=5)
    a = WhereWhatNetwork(random_state=1).partial_fit(X, P, T)
    b = WhereWhatNetwork(random_state=1).partial_fit(X, P, T)
    assert a.v2_.bottom_up_.tobytes() == b.v2_.bottom_up_.tobytes()
    assert a.pp_.top_down_.tobytes() == b.pp_.top_down_.tobytes()
    c = WhereWhatNetwork(random_state=1).partial_fit(X[::-1], P[::-1], T[::-1])
    c.fit(X, P, T)
    assert c.v2_.bottom_up_.tobytes() == a.v2_.bottom_up_.tobytes()
    assert c.n_samples_seen_ == 300


def test_save_load_gives_identical_predictions(trained, tmp_path):
    net, (X, P, T) = trained
    io.save(net, tmp_path / "wwn.safetensors")
    loaded = io.load(tmp_path / "wwn.safetensors")
    for kwargs in ({}, {"positions": P[:200]}, {"types": T[:200]}):
        a, b = net.predict(X[:200], **kwargs), loaded.predict(X[:200], **kwargs)
        np.testing.assert_array_equal(a.positions, b.positions)
        np.testing.assert_array_equal(a.types, b.types)


def test_respond_answers_as_predict_and_keeps_the_pre_responses(trained):
    net, (X, P, T) = trained
    for kwargs in ({}, {"positions": P}, {"types": T}):
        predicted, responded = net.predict(X, **kwargs), net.respond(X, **kwargs)
        for field in ("positions", "types", "v2_winners"):
            np.testing.assert_array_equal(getattr(responded, field), getattr(predicted, field))
    shapes = {name: getattr(responded, name).shape for name in ("v2", "pp", "it", "pm", "tm")}
    n = len(X)
    assert shapes == {"v2": (n, net.v2_.n_neurons), "pp": (n, net.pp_.n_neurons), "it": (n, net.it_.n_neurons),
                      "pm": (n, net.n_positions**2), "tm": (n, net.n_types)}
    # The motors' answers are the top-1 of the kept pre-responses among the neurons that may win.
    where = responded.positions[:, 0] * net.n_positions + responded.positions[:, 1]
    for values, layer, answer in ((responded.pm, net.pm_, where), (responded.tm, net.tm_, responded.types)):
        masked = np.where(layer.ages_ > 1, np.round(values, 12), -np.inf)
        np.testing.assert_array_equal(np.argmax(masked, axis=1), answer)
    # V2's winner: the top-1 at the place IT's search chose; without the search, the top-1 of all.
    search = net.it_search
    for k in (search, 1):
        responded = net.set_params(it_search=k).respond(X)
        masked = np.where(net.v2_.ages_ > 1, np.round(responded.v2, 12), -np.inf).reshape(n, -1, net.v2_depth)
        place = responded.v2_winners // net.v2_depth
        at_place = np.argmax(masked[np.arange(n), place], axis=1)
        np.testing.assert_array_equal(place * net.v2_depth + at_place, responded.v2_winners)
        if k == 1:
            np.testing.assert_array_equal(np.argmax(masked.reshape(n, -1), axis=1), responded.v2_winners)
    net.set_params(it_search=search)


def test_bad_input_raises_and_leaves_the_network_unchanged(trained):
    net, (X, P, T) = trained
    before = [layer.bottom_up_.copy() for layer in (net.v2_, net.pp_, net.it_)]
    seen = net.n_samples_seen_
    bad_nan = X[:2].copy()
    bad_nan[0, 0, 0] = np.nan
    cases = [
        ((X[:2, :39], P[:2], T[:2]), "shape"),
        ((bad_nan, P[:2], T[:2]), "NaN"),
        ((X[:2], np.array([[0, 20], [1, 1]]), T[:2]), "grid"),
        ((X[:2], P[:2], np.array([0, 5])), "types must be in 0..4"),
        ((X[:2], P[:2].astype(float), T[:2]), "integers"),
    ]
    for args, message in cases:
        with pytest.raises(ValueError, match=message):
            net.partial_fit(*args)
    with pytest.raises(ValueError, match="types must be in"):
        net.predict(X[:2], types=7)
    with pytest.raises(ValueError, match="not trained"):
        WhereWhatNetwork().predict(X[:1])
    with pytest.raises(ValueError, match="pulvinar_winner"):
        WhereWhatNetwork(pulvinar_winner="centre").partial_fit(X[:1], P[:1], T[:1])
    for layer, w in zip((net.v2_, net.pp_, net.it_), before):
        np.testing.assert_array_equal(layer.bottom_up_, w)
    assert net.n_samples_seen_ == seen


def test_other_sizes_work(paper):
    """Sizes are parameters: a 30x30 input with 11x11 objects and 2 depths."""
    from skimage.transform import resize

    small = resize(paper[0], (5, 11, 11), anti_aliasing=True)
    net = WhereWhatNetwork(n_types=5, input_size=30, object_size=11, v2_depth=2, pp_grid=(10, 10), it_grid=(5, 5), random_state=0)
    for epoch in range(3):
        X, P, T = where_what_stimuli(small, natural_images("train"), input_size=30, rng=epoch)
        net.partial_fit(X, P, T)
    pred = net.predict(X[:300])
    assert pred.positions.max() < 20 and pred.types.max() < 5
    assert np.mean(pred.types == T[:300]) > 0.4  # chance: 0.2


def test_wwn_command_writes_metrics_and_figures(tmp_path):
    args = ["wwn", "--epochs", "1", "--surround-sigma", "4", "--premotor-recruit-below", "0.3", "--out", str(tmp_path)]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert metrics["config"]["network"] == {"surround_sigma": 4.0, "premotor_recruit_below": 0.3}
    saved = io.load(tmp_path / "network.safetensors")
    assert saved.surround_sigma_ == 4.0 and saved.premotor_recruit_below == 0.3 and saved.recruit_below == 0.6
    epoch = metrics["epochs"][0]
    assert epoch["epoch"] == 1
    assert set(epoch) >= {"free", "position_given", "type_given", "train_seconds"}
    assert epoch["free"]["recognition"] > 0.4  # twice chance (five types) after one epoch
    errors = metrics["errors"]
    assert set(errors["recognition_per_type"]) == set(metrics["objects"])
    # The per-type rates average (equal counts per type) to the last epoch's recognition.
    assert np.mean(list(errors["recognition_per_type"].values())) == pytest.approx(epoch["free"]["recognition"])
    assert sum(errors["errors_by_predicted_type"].values()) == errors["n_errors"]
    per_background = errors["recognition_per_background"]
    assert set(per_background) == set(metrics["backgrounds"]["test"])
    assert min(per_background.values()) <= epoch["free"]["recognition"] <= max(per_background.values())
    errors_px = errors["position_error_px_per_background"]
    assert min(errors_px.values()) <= epoch["free"]["position_error_px"] <= max(errors_px.values())
    assert "Recognition and position error per test background" in (tmp_path / "report.md").read_text()
    for name in ("performance.png", "class_maps.png", "v2_templates.png", "v2_crs_depth1.png", "it_crs.png", "report.md"):
        assert (tmp_path / name).stat().st_size > 500
    assert not (tmp_path / "v2_bottom_up_depth1.png").exists()  # shared templates: one figure, not 400 copies a depth


def test_an_unshared_v2_gets_its_weights_drawn_per_position(paper, tmp_path):
    from cortexdev.wwn.figures import write_figures

    X, P, T = where_what_stimuli(paper[0], natural_images("train"), n=40, rng=0)
    net = WhereWhatNetwork(random_state=0, **PER_NEURON).partial_fit(X, P, T)
    metrics = {"epochs": [{"epoch": 1, **net.evaluate(X, P, T)}], "dissertation": {"position_error_px": 1.1, "recognition": 0.95}}
    paths = write_figures(net, metrics, tmp_path)
    assert {f"v2_bottom_up_depth{d}" for d in (1, 2, 3)} <= set(paths) and "v2_templates" not in paths


def test_objects_from_a_folder_and_the_literal_variants(tmp_path, paper):
    from skimage.io import imsave

    from cortexdev.experiments.wwn import LITERAL_VARIANTS, load_objects

    for name, obj in zip(paper[2], paper[0]):
        imsave(tmp_path / f"{name}.png", (obj * 255).astype(np.uint8), check_contrast=False)
    objects, masks, names = load_objects(str(tmp_path))
    assert objects.shape == (5, 21, 21) and masks.dtype == bool
    assert sorted(names) == sorted(paper[2])
    # Loaded images are rescaled to [0, 1]: the same picture up to contrast.
    assert np.corrcoef(objects[names.index("cup")].ravel(), paper[0][2].ravel())[0, 1] > 0.99
    with pytest.raises(ValueError, match="folder"):
        load_objects(str(tmp_path / "missing"))
    literal = LITERAL_VARIANTS["all literal"]
    assert set(literal) == {
        "neighbourhood_layers", "exclude_unfired", "center_windows", "normalize_windows", "pulvinar_winner", "competition",
        "recruit_below", "premotor_recruit_below", "surround_sigma", "type_gate", "pp_feedback_gain", "g_slope", "init",
        "it_input", "v2_shared", "pulvinar_radius", "it_search", "it_standardize", "it_search_v2_weight",
        "it_grid",
    }
    assert literal["it_grid"] == (20, 20)  # the dissertation's IT
    assert literal["init"] == "gaussian" and literal["g_slope"] > 0
    assert literal["v2_shared"] is False and literal["pulvinar_radius"] == 1  # the dissertation's V2 and Eq. 5.1
    X, P, T = where_what_stimuli(paper[0], natural_images("train"), n=20, rng=0)
    WhereWhatNetwork(**literal).partial_fit(X, P, T).predict(X)


def test_classes_of_instances_from_sub_folders_hold_out_a_fifth(tmp_path):
    from skimage.io import imsave

    from cortexdev.experiments.wwn import load_objects

    rng = np.random.default_rng(0)
    for name, n in (("ankle boot", 11), ("bag", 5), ("single", 1)):
        (tmp_path / name).mkdir()
        for i in range(n):  # any size: each is resized to the object size
            side = 28 + i
            imsave(tmp_path / name / f"{i:02d}.png", (rng.random((side, side)) * 255).astype(np.uint8),
                   check_contrast=False)
    (tmp_path / "bag" / "notes.txt").write_text("not an image, ignored")
    train, train_masks, names = load_objects(str(tmp_path), seed=3)
    test, _, test_names = load_objects(str(tmp_path), seed=3, split="test")
    assert names == test_names == ["ankle boot", "bag", "single"]
    assert [len(a) for a in train] == [9, 4, 1] and [len(a) for a in test] == [2, 1, 1]
    assert train[0].shape[1:] == (21, 21) and train_masks[0].dtype == bool
    for a, b in zip(train[:2], test[:2]):  # held-out instances are never trained on
        assert not np.any(np.all(np.isclose(a[:, None], b[None]), axis=(2, 3)))
    np.testing.assert_array_equal(train[2], test[2])  # one instance: it is both
    again, _, _ = load_objects(str(tmp_path), seed=3)
    assert all(np.array_equal(a, b) for a, b in zip(train, again))
    X, P, T = where_what_stimuli(train, natural_images("train"), masks=train_masks, n=30, rng=0)
    assert X.shape == (30, 40, 40) and set(T) <= {0, 1, 2}
    (tmp_path / "empty").mkdir()
    with pytest.raises(ValueError, match="holds no images"):
        load_objects(str(tmp_path))


def test_wwn_command_on_classes_of_instances_with_the_nearest_neighbour_peer(tmp_path, paper):
    from skimage.io import imsave

    rng = np.random.default_rng(0)
    for name, obj in list(zip(paper[2], paper[0]))[:3]:  # three classes, each six noisy instances of a paper object
        (tmp_path / "objects" / name).mkdir(parents=True)
        for i in range(6):
            instance = np.clip(obj + rng.normal(0, 0.08, obj.shape), 0, 1)
            imsave(tmp_path / "objects" / name / f"{i}.png", (instance * 255).astype(np.uint8), check_contrast=False)
    out = tmp_path / "run"
    result = CliRunner().invoke(app, ["wwn", "--epochs", "1", "--objects", str(tmp_path / "objects"), "--nearest",
                                      "--out", str(out)])
    assert result.exit_code == 0, result.output
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["objects"] == sorted(paper[2][:3]) and metrics["n_test"] == 3 * 400
    nearest = metrics["baseline_nearest"]
    assert nearest["storage_elements"] == 3 * 5  # one instance in each class of six is held out
    assert nearest["free"]["recognition"] > 0.9 and nearest["free"]["position_error_px"] < 1.0
    assert metrics["epochs"][0]["free"]["recognition"] > 0.5  # chance: a third
    assert "sliding-window 1-NN over the training instances" in (out / "report.md").read_text()


def test_validation_leaves_one_training_photograph_out(tmp_path, monkeypatch):
    from cortexdev.experiments import wwn as experiment

    real = experiment.natural_images

    def training_only(split="train", **kwargs):
        assert split == "train", "model selection must never load the test photographs"
        return real(split, **kwargs)

    monkeypatch.setattr(experiment, "natural_images", training_only)
    scores = experiment.validate(experiment.Config(epochs=1, seed=1), ["moon", "brick"])
    assert list(scores["folds"]) == ["moon", "brick"]
    for mode, values in scores["mean"].items():
        for key, value in values.items():
            assert value == pytest.approx(np.mean([f[mode][key] for f in scores["folds"].values()]))
    assert scores["mean"]["free"]["recognition"] > 0.6  # one epoch; chance is 20 %
    with pytest.raises(ValueError, match="training photographs"):
        experiment.validate(experiment.Config(epochs=1), ["hubble_deep_field"])
    result = CliRunner().invoke(app, ["wwn-validate", "--epochs", "1", "--photographs", "moon", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    written = json.loads((tmp_path / "validation.json").read_text())
    assert written["folds"]["moon"] == scores["folds"]["moon"]  # same seed, same fold
    bad = CliRunner().invoke(app, ["wwn-validate", "--epochs", "1", "--photographs", "gravel"])
    assert bad.exit_code != 0 and "training photographs" in bad.output


def test_report_sets_the_cnn_peer_beside_the_network():
    pytest.importorskip("torch")
    from cortexdev.experiments.wwn import Config, report, run

    result = run(Config(epochs=1, baseline=True))
    cnn = result.metrics["baseline_cnn"]
    assert cnn["epochs"][0]["epoch"] == 1 and cnn["n_parameters"] > 0
    assert cnn["n_test"] == result.metrics["n_test"]
    text = report(result.metrics)
    assert "two-head CNN" in text and f"{cnn['n_parameters']:,}" in text


@pytest.mark.skipif(not FASHION_MNIST_DIR.is_dir(), reason="Debian package dataset-fashion-mnist is not installed")
def test_learns_a_second_object_set(garments):
    """Any five 21x21 objects: the first test item of Fashion-MNIST classes 0-4, two epochs, held-out backgrounds."""
    objects = garments
    net = WhereWhatNetwork(n_types=5, random_state=0)
    for epoch in range(2):
        net.partial_fit(*where_what_stimuli(objects, natural_images("train"), rng=epoch))
    scores = net.evaluate(*where_what_stimuli(objects, natural_images("test"), rng=99))
    # Chance is 20 % and about 10 px; the 30-epoch targets are the slow test below.
    assert scores["free"]["recognition"] > 0.95
    assert scores["free"]["position_error_px"] < 1.1


@pytest.mark.slow
@pytest.mark.parametrize("objects", ["paper", "garments"])
def test_thirty_epochs_meet_the_targets_on_held_out_backgrounds(objects, tmp_path):
    """Issue targets, seed 0: >= 99 % / <= 0.7 px at epoch 30 and >= 95 % / <= 1.1 px by epoch 3, on both object sets;
    on the paper task, position given recognises at least as well as free viewing and type given finds at least as well.

    The type-given property is §5.8's top-down attention, so it is asserted without IT's search (``it_search=1``,
    the same trained network): with the search, free viewing finds the paper objects to 0.04 px and the two modes
    differ by a pixel on two of the 2 000 test images, which type given also misses without the search.
    The garments are the first test item of Fashion-MNIST classes 0-4, passed as a folder of images.
    """
    from cortexdev.experiments.wwn import Config, run

    spec = objects
    if objects == "garments":
        if not FASHION_MNIST_DIR.is_dir():
            pytest.skip("Debian package dataset-fashion-mnist is not installed")
        from skimage.io import imsave

        images, labels = fashion_mnist(split="test")
        for c in range(5):
            imsave(tmp_path / f"{c}.png", images[np.flatnonzero(labels == c)[0]], check_contrast=False)
        spec = str(tmp_path)
    result = run(Config(epochs=30, objects=spec, seed=0))
    epochs = result.metrics["epochs"]
    third, last = epochs[2]["free"], epochs[-1]
    assert third["recognition"] >= 0.95 and third["position_error_px"] <= 1.1
    assert last["free"]["recognition"] >= 0.99 and last["free"]["position_error_px"] <= 0.7
    assert last["type_given"]["position_error_px"] <= 0.7
    if objects == "paper":
        assert last["position_given"]["recognition"] >= last["free"]["recognition"]
        from cortexdev.experiments.wwn import load_objects

        test_objects, _, _ = load_objects("paper", seed=0, split="test")  # run's test set: the first draw of its rng
        test = where_what_stimuli(test_objects, natural_images("test"), rng=np.random.default_rng(0))
        top_down = result.network.set_params(it_search=1).evaluate(*test)
        assert top_down["free"]["recognition"] >= 0.99
        assert top_down["position_given"]["recognition"] >= top_down["free"]["recognition"]
        assert top_down["type_given"]["position_error_px"] <= top_down["free"]["position_error_px"]


def test_a_size_changed_by_set_params_after_training_is_refused_until_fit_builds_anew(paper):
    """Changed sizes once reached the compiled kernels, which index by the areas' shapes; now they are refused."""
    objects, _, _ = paper
    X, P, T = where_what_stimuli(objects, natural_images("train"), n=60, rng=0)
    net = WhereWhatNetwork(n_types=5, random_state=0).partial_fit(X, P, T)
    before = {k: v.copy() for k, v in vars(net.v2_).items() if isinstance(v, np.ndarray)}
    answer = net.predict(X[:10])
    for params in ({"n_types": 6}, {"v2_depth": 4}, {"pp_grid": (10, 10)}, {"it_grid": (5, 5)}, {"object_size": 19},
                   {"input_size": 44}):
        old = {name: getattr(net, name) for name in params}
        net.set_params(**params)
        for call in (lambda: net.predict(X[:10]), lambda: net.partial_fit(X[:2], P[:2], T[:2])):
            with pytest.raises(ValueError, match="fit\\(\\) builds the network anew"):
                call()
        net.set_params(**old)
    for name, value in before.items():
        np.testing.assert_array_equal(vars(net.v2_)[name], value, err_msg=name)
    again = net.predict(X[:10])
    assert (again.positions == answer.positions).all() and (again.types == answer.types).all()
    with pytest.raises(ValueError, match="n_iterations must be at most"):
        WhereWhatNetwork(n_types=5, n_iterations=10**9).partial_fit(X[:2], P[:2], T[:2])
    refit = net.set_params(v2_depth=2).fit(X, P, T)
    assert refit.v2_.grid[2] == 2


@pytest.mark.skipif(not FASHION_MNIST_DIR.is_dir(), reason="Debian package dataset-fashion-mnist is not installed")
def test_the_fashion_test_images_draw_from_test_instances_items_a_class():
    from cortexdev.data.fashion import fashion_mnist
    from cortexdev.experiments.wwn import load_objects

    objects, _, names = load_objects("fashion-mnist", seed=3, split="test", test_instances=7)
    assert len(objects) == len(names) == 10 and all(stack.shape == (7, 21, 21) for stack in objects)
    default, _, _ = load_objects("fashion-mnist", seed=3, split="test")
    assert all(stack.shape == (50, 21, 21) for stack in default)
    every, _, _ = load_objects("fashion-mnist", seed=3, split="test", test_instances=1000)
    _, labels = fashion_mnist(split="test")
    assert [len(stack) for stack in every] == np.bincount(labels).tolist()  # the whole test split
    assert len({stack.tobytes() for stack in every[0]}) == 1000  # each item once
    for bad in (0, 1001, 2.5, "50"):
        with pytest.raises(ValueError, match="test_instances"):
            load_objects("fashion-mnist", split="test", test_instances=bad)
