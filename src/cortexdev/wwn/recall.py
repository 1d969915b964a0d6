"""The Where-What Network's test-time kernels: its iterations without learning, in the three attention modes (§5.8.4).

:func:`predict` and :func:`respond` run each sample's iterations (:func:`_test_sample`): no pulvinar, no
learning, PM or TM imposed for position- or object-based attention, free viewing otherwise. With IT reading
V1 (``it_input="pooled"``), IT's cosines to the attended window's code are computed for the neurons that may
win alone (:func:`~cortexdev.wwn.kernels.candidate_cosines32`), the first iteration's for a whole block in one
product (:func:`first_it_bottom_up`), and IT's search chooses among V2's best places (:func:`search_candidates`).
The area steps and the V1 code are :mod:`cortexdev.wwn.kernels`'s; this module holds only their order at
test time.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from cortexdev.layers import kernels
from cortexdev.pathway.pooled import code_from_map, v1_map
from cortexdev.wwn.kernels import attended_code, candidate_cosines32, compete, standardize

SEARCH_SPACING = 1
"""IT's search (:func:`search_candidates`): candidate positions lie more than this many positions apart per axis."""


@njit(cache=True, inline="always")
def _respond_top1(area, bottom, top, separate, candidates, y, post):
    """An area at test time: compete, and only the winner responds (no learning); returns the winner."""
    winner = compete(area, bottom, top, separate, candidates, post)
    y[:] = 0.0
    y[winner] = post[winner]
    return winner


@njit(cache=True)
def _respond_top_k(area, bottom, top, separate, candidates, k, offsets, y, post, firing):
    """An area at test time with ``k`` winners (a population): the top-k candidates respond; returns the first."""
    winner = compete(area, bottom, top, separate, candidates, post)
    y[:] = 0.0
    y[winner] = post[winner]
    k = min(k, np.sum(candidates))
    if k > 1:
        firing[:] = False
        kernels.compete_row(post, k, offsets, area.grid, candidates, firing)
        for i in range(post.shape[0]):
            if firing[i]:
                y[i] = post[i]
    return winner


class TestWork(NamedTuple):
    """The test-time work arrays of one call; after a sample, each area's pre-response of the last iteration."""

    v2_top: np.ndarray
    pp_bottom: np.ndarray
    it_bottom: np.ndarray
    v2_pre: np.ndarray
    pp_pre: np.ndarray
    it_pre: np.ndarray
    pp_top: np.ndarray
    it_top: np.ndarray
    y2: np.ndarray
    yp: np.ndarray
    yi: np.ndarray
    pm_pre: np.ndarray
    tm_pre: np.ndarray
    z2: np.ndarray
    """V2's top-down input: the PP (times ``pp_gain``) and IT responses of the previous iteration."""
    it_firing: np.ndarray
    window: np.ndarray
    """(1, size, size) and (1, n_it inputs): the attended window and its V1 code, when IT reads V1."""
    code: np.ndarray
    cached_at: np.ndarray
    """(slots,) int64: the positions whose IT bottom-up cosines ``cached`` holds for the sample (-1: a free slot)."""
    cached: np.ndarray
    """(slots, n_it): IT's bottom-up cosines at the windows of ``cached_at`` (each window coded once a sample)."""
    position_scores: np.ndarray
    """(positions,): V2's best candidate pre-response at each position (:func:`search_candidates`)."""
    chosen: np.ndarray
    """(it_search,) int64: an iteration's candidate positions."""
    map_fields: np.ndarray
    """With the search, the image's V1 map (:func:`v1_map`): the float32 V1 fields and their mean, the gathered"""
    patches: np.ndarray
    map_dots: np.ndarray
    """patches, their triangle responses (float32) and their contrast energies."""
    map_energy: np.ndarray


@njit(cache=True)
def test_work(areas, wiring, fields32):
    """The work arrays of a test-time call: ``wiring.it_search`` candidate positions an iteration, V1's map of an
    image when the search codes many of its windows, ``fields32`` the float32 V1 fields (unused unless IT reads V1)."""
    v2, pp, it, pm, tm = areas
    n2, npp, nit = v2.bottom_up.shape[0], pp.bottom_up.shape[0], it.bottom_up.shape[0]
    size, search = wiring.object_size, max(1, wiring.it_search)
    slots = search * (wiring.n_iterations + 1)
    side = v2.grid[1] + size - wiring.v1[1] if search > 1 else 0  # patches per side of the whole image
    n_filters = fields32.shape[1]
    map_fields = np.empty((fields32.shape[0], n_filters + 1), dtype=np.float32)
    map_fields[:, :n_filters] = fields32
    for a in range(fields32.shape[0]):
        map_fields[a, n_filters] = np.mean(wiring.v1[0][a]) if search > 1 else 0.0
    return TestWork(np.empty(n2), np.empty(npp), np.empty(nit), np.empty(n2), np.empty(npp), np.empty(nit),
                    np.zeros(npp), np.zeros(nit), np.zeros(n2), np.zeros(npp), np.zeros(nit),
                    np.empty(pm.bottom_up.shape[0]), np.empty(tm.bottom_up.shape[0]), np.zeros(npp + nit),
                    np.zeros(nit, dtype=np.bool_), np.zeros((1, size, size)), np.zeros((1, it.bottom_up.shape[1])),
                    np.full(slots, -1, dtype=np.int64), np.zeros((slots, nit)), np.empty(n2 // v2.grid[2]),
                    np.zeros(search, dtype=np.int64), map_fields,
                    np.zeros((side * side, fields32.shape[0]), dtype=np.float32),
                    np.zeros((side * side, n_filters + 1), dtype=np.float32), np.zeros(side * side))


@njit(cache=True, inline="always")
def _best_among(values, candidates, start, stop):
    """(index, value) of the largest of ``values[start:stop]`` among the candidates, the first of equals; (-1, -inf)
    with none: V2's best neuron at a position, IT's best match to a window."""
    best, top = -1, -np.inf
    for i in range(start, stop):
        if candidates[i] and values[i] > top:
            best, top = i, values[i]
    return best, top


@njit(cache=True)
def search_candidates(v2_pre, candidates, depth, n_pos, k, scores, chosen):
    """V2's ``k`` best positions for IT's search into ``chosen``; returns how many there are (fewer on a small grid).

    A position scores V2's best candidate pre-response there (``scores``
    receives them, then is spent); each pick is the best position more than
    :data:`SEARCH_SPACING` positions (per axis) from every earlier pick, so
    that the candidates are different places, not one object's neighbours.
    """
    n = n_pos * n_pos
    for p in range(n):
        scores[p] = _best_among(v2_pre, candidates, p * depth, (p + 1) * depth)[1]
    m = 0
    while m < k:
        p, top = -1, -np.inf
        for q in range(n):
            if scores[q] > top:
                p, top = q, scores[q]
        if p < 0:
            break
        chosen[m] = p
        m += 1
        r, c = p // n_pos, p % n_pos
        for a in range(max(0, r - SEARCH_SPACING), min(n_pos, r + SEARCH_SPACING + 1)):
            for b in range(max(0, c - SEARCH_SPACING), min(n_pos, c + SEARCH_SPACING + 1)):
                scores[a * n_pos + b] = -np.inf
    return m


@njit(cache=True)
def _cosines_at(p, image, it, wiring, work, it32, n_pos):
    """The slot of ``work.cached`` that holds IT's bottom-up cosines at position ``p``'s window, coding it if none does."""
    free = -1
    for i in range(work.cached_at.shape[0]):
        if work.cached_at[i] == p:
            return i
        if free < 0 and work.cached_at[i] < 0:
            free = i
    if free < 0:
        free = work.cached_at.shape[0] - 1
    attended_code(image, p // n_pos, p % n_pos, wiring.object_size, wiring.v1, work.window, work.code)
    if wiring.it_standardize:
        standardize(work.code[0], wiring.it_moments)
    candidate_cosines32(it32, it.bottom_norms, work.code[0], work.cached[free])
    work.cached_at[free] = p
    return free


@njit(cache=True)
def _search(w2, image, it, candidates, wiring, work, it32, depth, n_pos):
    """IT's search (``it_search`` > 1): (V2's winner, its window's slot in ``work.cached``) after IT chose the place.

    Among V2's candidate positions (:func:`search_candidates` on the
    iteration's mixed pre-responses in ``work.v2_pre``), attention goes to the
    one whose window IT's winner matches best (IT's mixed pre-response, so a
    given type searches for itself), plus ``wiring.search_v2_weight`` times V2's best
    pre-response there; ties go to V2's better candidate. V2's
    winner becomes its best candidate neuron there and alone responds (``work.y2``).
    """
    m = search_candidates(work.v2_pre, candidates[0], depth, n_pos, wiring.it_search, work.position_scores, work.chosen)
    best_slot, best_p, best = -1, -1, -np.inf
    for i in range(m):
        p = work.chosen[i]
        slot = _cosines_at(p, image, it, wiring, work, it32, n_pos)
        j = compete(it, work.cached[slot], work.it_top, wiring.separate, candidates[2], work.it_pre)
        if j < 0:
            continue
        score = work.it_pre[j]
        if wiring.search_v2_weight > 0.0:
            score += wiring.search_v2_weight * _best_among(work.v2_pre, candidates[0], p * depth, (p + 1) * depth)[1]
        if score > best:
            best_slot, best_p, best = slot, p, score
    if best_slot < 0:  # IT has no candidate neuron: V2's winner stays
        return w2, _cosines_at(w2 // depth, image, it, wiring, work, it32, n_pos)
    w2 = _best_among(work.v2_pre, candidates[0], best_p * depth, (best_p + 1) * depth)[0]
    work.y2[:] = 0.0
    work.y2[w2] = work.v2_pre[w2]
    return w2, best_slot


@njit(cache=True)
def best_match(cosines, candidates):
    """IT's best bottom-up cosine among its candidate neurons (-inf with none): how well IT knows a window."""
    return _best_among(cosines, candidates, 0, cosines.shape[0])[1]


@njit(cache=True)
def _block_cosines(codes, it32, w_norm, rows, slots, wiring, it_bottom):
    """``it_bottom[rows[i], slots[i]]`` = IT's bottom-up cosines to ``codes[i]`` (standardised in place first, with
    ``wiring.it_standardize``), one float32 matrix product over the neurons of ``it32``
    (:func:`~cortexdev.wwn.kernels.candidate_cosines32`); the other neurons' entries are left as they are (zero)."""
    if wiring.it_standardize:
        for i in range(codes.shape[0]):
            standardize(codes[i], wiring.it_moments)
    W32, neurons = it32
    dots = np.dot(codes.astype(np.float32), W32.T)
    for i in range(codes.shape[0]):
        x_norm = np.sqrt(np.dot(codes[i], codes[i]))
        for j in range(neurons.shape[0]):
            it_bottom[rows[i], slots[i], neurons[j]] = kernels.cosine(float(dots[i, j]), w_norm[neurons[j]], x_norm)


@njit(cache=True)
def first_it_bottom_up(bottom_up, images, areas, candidates, wiring, work, fields32, it32, first, it_bottom):
    """With IT reading V1: each sample's IT bottom-up cosines at the windows of its first iteration.

    A first iteration's V2 has no top-down input (the PP and IT responses are
    still silent in every attention mode), so the windows it attends are
    known before the sample's iterations: ``first[s]`` (K,) receives the
    positions (V2's winner's first, then, with ``it_search`` > 1 where IT
    does not know that window (:func:`best_match` below ``it_search_below``),
    the search's other candidates; -1 past the last) and ``it_bottom[s]``
    (K, n_it) their cosines, for the whole block in two matrix products
    instead of one matrix-vector product per window (:func:`_test_sample`
    starts its cache from them). The search's windows are coded from the
    image's V1 map (:func:`v1_map`). The products are float32, as V2's
    batched bottom-up ones are: ``fields32`` the V1 fields, ``it32`` (W32,
    neurons) the rows of IT's bottom-up weights of the neurons that may win
    (:func:`~cortexdev.wwn.kernels.candidate_cosines32`; the norms stay float64's).
    """
    v2, it = areas[0], areas[2]
    depth, n_pos = v2.grid[2], v2.grid[1]
    n, k = first.shape
    size, n_in = wiring.object_size, it.bottom_up.shape[1]
    codes = np.zeros((n, n_in))
    v1 = (fields32, wiring.v1[1], wiring.v1[2], wiring.v1[3], wiring.v1[4])
    places = np.full((n, k), -1, dtype=np.int64)
    work.z2[:] = 0.0
    kernels.sparse_cosine(v2.top_down, v2.top_norms, work.z2, work.v2_top)
    for s in range(n):
        w2 = _respond_top1(v2, bottom_up[s], work.v2_top, wiring.separate, candidates[0], work.y2, work.v2_pre)
        p = w2 // depth
        first[s, 0] = p
        attended_code(images[s], p // n_pos, p % n_pos, size, v1, work.window, codes[s : s + 1])
        if k > 1:
            m = search_candidates(work.v2_pre, candidates[0], depth, n_pos, k, work.position_scores, work.chosen)
            places[s, :m] = work.chosen[:m]
    _block_cosines(codes, it32, it.bottom_norms, np.arange(n), np.zeros(n, dtype=np.int64), wiring, it_bottom)
    if k == 1:
        return
    searching = np.zeros(n, dtype=np.bool_)
    count = 0
    for s in range(n):
        if best_match(it_bottom[s, 0], candidates[2]) < wiring.it_search_below:
            searching[s] = True
            count += k - 1
    codes = np.zeros((count, n_in))
    rows, slots = np.zeros(count, dtype=np.int64), np.zeros(count, dtype=np.int64)
    c = 0
    for s in range(n):
        if not searching[s]:
            continue
        v1_map(images[s], work.map_fields, wiring.v1[1], work.patches, work.map_dots, work.map_energy)
        slot = 1
        for i in range(k):
            p = places[s, i]
            if p < 0 or p == first[s, 0] or slot == k:
                continue
            code_from_map(images[s], work.map_dots, work.map_energy, p // n_pos, p % n_pos, size, wiring.v1,
                          codes[c : c + 1])
            first[s, slot], rows[c], slots[c] = p, s, slot
            slot += 1
            c += 1
    _block_cosines(codes[:c], it32, it.bottom_norms, rows[:c], slots[:c], wiring, it_bottom)


@njit(cache=True)
def _test_sample(bottom_up, image, given_position, given_type, areas, candidates, wiring, work, first, it_first, it32):
    """One sample's test-time iterations (no pulvinar, no learning); returns (V2 winner, PM winner, TM winner).

    ``image`` is the raw image (IT's V1 code reads it, when IT reads V1);
    ``first`` (K,) and ``it_first`` (K, n_it) hold IT's bottom-up cosines at
    the windows of the first iteration (:func:`first_it_bottom_up`; -1: none),
    the sample's cache starts from them; a window coded on the spot is read
    through ``it32``, the float32 copy of the weights of IT's neurons that may win
    (:func:`~cortexdev.wwn.kernels.candidate_cosines32`).
    ``work`` keeps every area's pre-response of the last iteration (PM's and TM's of the final responses).
    """
    v2, pp, it, pm, tm = areas
    npp = pp.bottom_up.shape[0]
    depth, n_pos = v2.grid[2], v2.grid[1]
    work.z2[:] = 0.0
    work.pp_top[:] = 0.0
    work.it_top[:] = 0.0
    if given_position >= 0:
        kernels.one_hot_cosine(pp.top_down, pp.top_norms, given_position, work.pp_top)
    if given_type >= 0:
        kernels.one_hot_cosine(it.top_down, it.top_norms, given_type, work.it_top)
    if wiring.it_pooled:
        work.cached_at[:] = -1
        for i in range(min(first.shape[0], work.cached_at.shape[0])):
            if first[i] >= 0:
                work.cached_at[i] = first[i]
                work.cached[i] = it_first[i]
    w2 = 0
    for _ in range(wiring.n_iterations):
        kernels.sparse_cosine(v2.top_down, v2.top_norms, work.z2, work.v2_top)
        w2 = _respond_top1(v2, bottom_up, work.v2_top, wiring.separate, candidates[0], work.y2, work.v2_pre)
        if wiring.it_pooled:
            slot = _cosines_at(w2 // depth, image, it, wiring, work, it32, n_pos)
            if wiring.it_search > 1 and best_match(work.cached[slot], candidates[2]) < wiring.it_search_below:
                w2, slot = _search(w2, image, it, candidates, wiring, work, it32, depth, n_pos)
            work.it_bottom[:] = work.cached[slot]
        else:
            kernels.sparse_cosine(it.bottom_up, it.bottom_norms, work.y2, work.it_bottom)
        kernels.sparse_cosine(pp.bottom_up, pp.bottom_norms, work.y2, work.pp_bottom)
        _respond_top1(pp, work.pp_bottom, work.pp_top, wiring.separate, candidates[1], work.yp, work.pp_pre)
        _respond_top_k(it, work.it_bottom, work.it_top, wiring.separate, candidates[2], wiring.it_k, wiring.winner_only,
                       work.yi, work.it_pre, work.it_firing)
        work.z2[:npp] = wiring.pp_gain * work.yp
        work.z2[npp:] = work.yi
    kernels.sparse_cosine(pm.bottom_up, pm.bottom_norms, work.yp, work.pm_pre)
    kernels.sparse_cosine(tm.bottom_up, tm.bottom_norms, work.yi, work.tm_pre)
    return w2, kernels.first_max(work.pm_pre, candidates[3]), kernels.first_max(work.tm_pre, candidates[4])


@njit(cache=True)
def _first_codes(bottom_up, images, areas, candidates, wiring, work, fields32, it32):
    """(first, it_first) for :func:`_test_sample`: :func:`first_it_bottom_up` when IT reads V1, else none."""
    n = bottom_up.shape[0]
    k = wiring.it_search if wiring.it_pooled else 1
    first = np.full((n, k), -1, dtype=np.int64)
    if not wiring.it_pooled:
        return first, np.zeros((n, k, 0))
    it_first = np.zeros((n, k, areas[2].bottom_up.shape[0]))
    first_it_bottom_up(bottom_up, images, areas, candidates, wiring, work, fields32, it32, first, it_first)
    return first, it_first


@njit(cache=True)
def respond(bottom_up, images, given_positions, given_types, areas, candidates, wiring, fields32, it32, out_positions,
            out_types, out_v2, responses):
    """:func:`predict`, also keeping each sample's pre-responses: ``responses`` is (V2, PP, IT, PM, TM), (N, n)
    each, or (0, n) each to keep none.

    V2, PP and IT: the pre-responses of the last iteration (mixed, Eq. 4.10);
    PM and TM: those the motors' answers are read from.
    """
    work = test_work(areas, wiring, fields32)
    first, it_first = _first_codes(bottom_up, images, areas, candidates, wiring, work, fields32, it32)
    keep = responses[0].shape[0] > 0
    for s in range(bottom_up.shape[0]):
        out_v2[s], out_positions[s], out_types[s] = _test_sample(
            bottom_up[s], images[s], given_positions[s], given_types[s], areas, candidates, wiring, work, first[s],
            it_first[s], it32
        )
        if keep:
            responses[0][s] = work.v2_pre
            responses[1][s] = work.pp_pre
            responses[2][s] = work.it_pre
            responses[3][s] = work.pm_pre
            responses[4][s] = work.tm_pre


@njit(cache=True)
def predict(bottom_up, images, given_positions, given_types, areas, candidates, wiring, fields32, it32, out_positions,
            out_types, out_v2):
    """Test-time iterations (no pulvinar, no learning) from the V2-L4 pre-responses ``bottom_up`` of raw ``images``.

    ``given_positions[s] >= 0`` imposes PM (position-based attention),
    ``given_types[s] >= 0`` imposes TM (object-based attention); -1 is free viewing.
    ``candidates`` holds, per area, the neurons that may win. With IT reading
    V1, ``fields32`` is a float32 copy of the V1 fields and ``it32`` (W32, neurons) one of the bottom-up weights
    of IT's neurons that may win, and their indices (:func:`~cortexdev.wwn.kernels.candidate_cosines32`);
    otherwise they are unused. :func:`respond` with no pre-responses kept.
    """
    v2, pp, it, pm, tm = areas
    none = (np.zeros((0, v2.bottom_up.shape[0])), np.zeros((0, pp.bottom_up.shape[0])), np.zeros((0, it.bottom_up.shape[0])),
            np.zeros((0, pm.bottom_up.shape[0])), np.zeros((0, tm.bottom_up.shape[0])))
    respond(bottom_up, images, given_positions, given_types, areas, candidates, wiring, fields32, it32, out_positions,
            out_types, out_v2, none)
