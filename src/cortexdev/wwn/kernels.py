"""The Where-What Network's wiring, compiled: V2 -> PP/IT -> PM/TM, one area step at a time (§5.6-5.7).

Every step calls the in-place layer's kernels (:mod:`cortexdev.layers.kernels`)
on an :class:`~cortexdev.layers.kernels.Area`: the arithmetic of the
pre-response, the competition, the recruitment and the Hebbian update lives
there. This module holds what is the network's own: V2's local windows read
in place from the image (Eq. 5.2), the pulvinar (Eq. 5.1), the type gate,
IT's view of the window V2 attends through V1 (:func:`attended_code`, with
``it_input="pooled"``), the traces the figures use, and the order of the areas. V2's top-down input
is the PP and IT responses of the previous iteration.

Neuron grids are C-ordered (``(r * cols + c) * depth + d``), so V2 neuron i
sits at position ``i // depth`` and reads that position's window.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

from cortexdev.layers import kernels
from cortexdev.pathway.pooled import pooled_code
from cortexdev.plasticity import phi_scalar

WINDOW_WINNER, GLOBAL_WINNER = 0, 1
SCALE_FLOOR = 1.0
"""IT's input standardisation (:func:`adapt_moments`): each input's scale is its amnesic
standard deviation plus this fraction of the inputs' mean standard deviation, so that an input that hardly varies is
not magnified when a window brings it something new (docs/design-notes.md, "it_standardize": 0.05 magnified the
near-silent inputs of thin digits and lost 5-7 points on them)."""


class Wiring(NamedTuple):
    """The network's constants, as the kernels take them."""

    object_size: int
    center: bool
    """Mean-centre each window (Eq. 5.2 on the centred window)."""
    normalize: bool
    """Scale each centred window to unit length before V2 learns it."""
    pulvinar_winner: int
    """WINDOW_WINNER or GLOBAL_WINNER."""
    pulvinar_radius: int
    """The pulvinar window in training: positions within this many of the object's, per axis (1: Eq. 5.1)."""
    separate: bool
    """Eq. 5.4-5.5 read literally (:func:`cortexdev.layers.kernels.mix_separate`)."""
    gamma_v2: float
    n_iterations: int
    hood_samples: int
    """Presentations, counted from the first, with neighbourhood updates."""
    hood_all_layers: bool
    recruit_below: float
    idle_samples: int
    premotor_recruit_below: float
    type_gate: float
    pp_gain: float
    offsets: np.ndarray
    """(M, 3) grid offsets of the neighbourhood phase."""
    winner_only: np.ndarray
    """(1, 3) zero offset: the winner alone, after the phase."""
    it_pooled: bool
    """IT reads the pooled V1 code of the attended window (:func:`attended_code`), not V2's response."""
    it_k: int
    """IT neurons that fire at test time (the population TM reads)."""
    it_recruit_below: float
    """With ``it_pooled``: an IT winner whose bottom-up cosine is below this gives way to an unfired neuron."""
    v1: tuple
    """With ``it_pooled``, the V1 code's constants (fields (p*p, F), patch p, cell_of, cells per side, contrast floor)."""
    v2_shared: bool
    """V2's bottom-up weights are ``depth`` templates shared by every position (:func:`share_template`)."""
    it_search: int
    """With ``it_pooled``, at test time: V2's candidate positions an iteration that IT's match chooses among (1: V2's winner)."""
    it_search_below: float
    """IT searches where its best bottom-up cosine at V2's winner's window is below this."""
    search_v2_weight: float
    """IT's search scores a place by IT's best mixed pre-response to its window plus this times V2's best there."""
    it_standardize: bool
    """With ``it_pooled``: IT reads each V1 code standardised by the moments of the codes it has seen (:func:`standardize`)."""
    it_moments: np.ndarray
    """(3, F) the amnesic mean, variance and scale of each code input (:func:`adapt_moments`), learned in training."""
    it_seen: np.ndarray
    """(1,) int64: the codes the moments have averaged (their age)."""


class Scratch(NamedTuple):
    """One area's work arrays, allocated once per call and reused by every step."""

    bottom: np.ndarray
    top: np.ndarray
    mixed: np.ndarray
    post: np.ndarray
    everyone: np.ndarray
    """(n,) bool, all True: no neuron is excluded."""
    firing: np.ndarray
    gated: np.ndarray
    rows: np.ndarray
    """(n,) int64: the input row each neuron reads."""
    motor: np.ndarray
    """(m,) the imposed motor, one-hot, for the top-down update."""


@njit(cache=True)
def scratch(area, rows):
    n = area.bottom_up.shape[0]
    return Scratch(np.empty(n), np.empty(n), np.empty(n), np.empty(n), np.ones(n, dtype=np.bool_),
                   np.zeros(n, dtype=np.bool_), np.zeros(n, dtype=np.bool_), rows, np.zeros(area.top_down.shape[1]))


class Traces(NamedTuple):
    """What training records beside the weights (figures, recruitment)."""

    v2_crs: np.ndarray
    pp_crs: np.ndarray
    it_crs: np.ndarray
    pp_class_counts: np.ndarray
    it_class_counts: np.ndarray
    v2_last_fired: np.ndarray


# ------------------------------------------------------------ V2's windows
@njit(cache=True)
def windows_of(image, size, center, normalize, out):
    """All size x size windows of ``image`` (stagger 1), flattened, optionally mean-centred and scaled to unit length."""
    n_pos = image.shape[0] - size + 1
    m = size * size
    for r in range(n_pos):
        for c in range(n_pos):
            p = r * n_pos + c
            k = 0
            total = 0.0
            squares = 0.0
            for a in range(size):
                for b in range(size):
                    v = image[r + a, c + b]
                    out[p, k] = v
                    total += v
                    squares += v * v
                    k += 1
            mean = total / m if center else 0.0
            scale = 1.0
            if normalize:
                norm = np.sqrt(max(squares - m * mean * mean, 0.0))
                scale = 1.0 / norm if norm > 0.0 else 1.0
            if center or normalize:
                for k in range(m):
                    out[p, k] = (out[p, k] - mean) * scale


@njit(cache=True, inline="always")
def _window_moments(image, r, c, size, center):
    """The mean (0 without centring) and the centred norm of the window at (r, c)."""
    total = 0.0
    squares = 0.0
    for a in range(size):
        for b in range(size):
            v = image[r + a, c + b]
            total += v
            squares += v * v
    k = size * size
    mean = total / k if center else 0.0
    return mean, np.sqrt(max(squares - k * mean * mean, 0.0))


@njit(cache=True, inline="always")
def _window_cosine(image, w, w_norm, r, c, size, mean, x_norm):
    """Eq. 5.2 for one neuron: cos(w, x - mean), x the window at (r, c), read in place.

    ``w . (x - m) = w . x - m sum(w)`` and ``|x - m|^2 = |x|^2 - size^2 m^2``.
    """
    if w_norm == 0.0 or x_norm == 0.0:
        return 0.0
    dot = 0.0
    w_sum = 0.0
    for a in range(size):
        row = image[r + a, c : c + size]
        base = a * size
        for b in range(size):
            dot += w[base + b] * row[b]
            w_sum += w[base + b]
    return (dot - mean * w_sum) / (w_norm * x_norm)


@njit(cache=True)
def v2_bottom_up(images, W, w_norm, size, depth, center, out):
    """V2-L4 pre-responses (Eq. 5.2) of images, (N, n_v2), one image at a time, read in place in float64.

    Training computes the same cosines from the windows it learns
    (:func:`v2_bottom_up_of_windows`), prediction as float32 matrix products
    over a batch (:meth:`cortexdev.wwn.WhereWhatNetwork.v2_bottom_up`).
    """
    n_pos = images.shape[1] - size + 1
    for t in range(images.shape[0]):
        image = images[t]
        for r in range(n_pos):
            for c in range(n_pos):
                mean, x_norm = _window_moments(image, r, c, size, center)
                for d in range(depth):
                    i = (r * n_pos + c) * depth + d
                    out[t, i] = _window_cosine(image, W[i], w_norm[i], r, c, size, mean, x_norm)


@njit(cache=True)
def window_norms(windows, out):
    """out[p] = |windows[p]|: the lengths of :func:`windows_of`'s windows (1, or 0 for a flat one, when scaled)."""
    for p in range(windows.shape[0]):
        out[p] = np.sqrt(np.dot(windows[p], windows[p]))


@njit(cache=True)
def v2_bottom_up_of_windows(W, w_norm, windows, x_norms, depth, out):
    """Eq. 5.2 from one image's windows as training learns them (:func:`windows_of`, mean-centred with
    ``center``): ``out[i] = cos(W[i], windows[i // depth])``, one contiguous dot product a neuron.

    The same cosines as :func:`v2_bottom_up` on that image, to rounding (the window is centred and,
    with ``normalize``, scaled before the product instead of after it); ``x_norms`` from :func:`window_norms`.
    """
    for i in range(W.shape[0]):
        p = i // depth
        out[i] = kernels.cosine(np.dot(W[i], windows[p]), w_norm[i], x_norms[p])


@njit(cache=True)
def shared_bottom_up(templates, t_norms, windows, x_norms, depth, out):
    """:func:`v2_bottom_up_of_windows` with shared templates: ``out[i] = cos(templates[i % depth], windows[i // depth])``."""
    for i in range(out.shape[0]):
        d = i % depth
        out[i] = kernels.cosine(np.dot(templates[d], windows[i // depth]), t_norms[d], x_norms[i // depth])


@njit(cache=True)
def share_template(v2, winner, windows, x_norms, templates, t_norms, firing, b4, last_fired, now):
    """With shared templates, after V2 learned: the winner's new weights become its depth's template.

    Every neuron of that depth takes the template's age and counts as having
    fired now (so no position of a shared template idles), and its bottom-up
    cosine is that of the template at its window; a firing neighbour's own
    update of its (stale) row is discarded, its cosine the template's. The
    rows are written back by :func:`broadcast_templates` after the call.
    """
    depth = v2.grid[2]
    d = winner % depth
    templates[d] = v2.bottom_up[winner]
    t_norms[d] = v2.bottom_norms[winner]
    age = v2.ages[winner]
    for i in range(b4.shape[0]):
        if i % depth == d:
            v2.ages[i] = age
            last_fired[i] = now
        if i % depth == d or firing[i]:
            e = i % depth
            b4[i] = kernels.cosine(np.dot(templates[e], windows[i // depth]), t_norms[e], x_norms[i // depth])


@njit(cache=True)
def broadcast_templates(v2, templates, t_norms):
    """Every V2 neuron's bottom-up weights and norm from its depth's shared template."""
    depth = v2.grid[2]
    for i in range(v2.bottom_up.shape[0]):
        v2.bottom_up[i] = templates[i % depth]
        v2.bottom_norms[i] = t_norms[i % depth]


@njit(cache=True)
def _refresh_v2_bottom_up(W, w_norm, windows, x_norms, depth, firing, b4):
    """Eq. 5.2 again for the firing neurons of V2, after they learned (:func:`v2_bottom_up_of_windows`)."""
    for i in range(W.shape[0]):
        if firing[i]:
            p = i // depth
            b4[i] = kernels.cosine(np.dot(W[i], windows[p]), w_norm[i], x_norms[p])


@njit(cache=True)
def window_stats(images, size, center, mean, norm):
    """Per image and window position: the window's mean (0 without centring) and its centred norm.

    One integral image per image (no batch-sized temporaries); ``mean`` and
    ``norm`` are (n, n_pos, n_pos).
    """
    n, side = images.shape[0], images.shape[1]
    n_pos = side - size + 1
    k = size * size
    total = np.zeros((side + 1, side + 1))
    squares = np.zeros((side + 1, side + 1))
    for t in range(n):
        for a in range(side):
            row_total = 0.0
            row_squares = 0.0
            for b in range(side):
                v = images[t, a, b]
                row_total += v
                row_squares += v * v
                total[a + 1, b + 1] = total[a, b + 1] + row_total
                squares[a + 1, b + 1] = squares[a, b + 1] + row_squares
        for r in range(n_pos):
            for c in range(n_pos):
                s1 = total[r + size, c + size] - total[r, c + size] - total[r + size, c] + total[r, c]
                s2 = squares[r + size, c + size] - squares[r, c + size] - squares[r + size, c] + squares[r, c]
                m = s1 / k if center else 0.0
                mean[t, r, c] = m
                norm[t, r, c] = np.sqrt(max(s2 - k * m * m, 0.0))


@njit(cache=True)
def attended_code(image, r, c, size, v1, window, out):
    """The pooled V1 code of the ``size`` x ``size`` window at (r, c), scaled to unit length, into ``out`` (1, F).

    The code of :class:`cortexdev.pathway.pooled.PooledCoder` (``window_size=size``, its
    default bank and grid), computed by its own kernel on the window read in place:
    the window scaled to peak 1, the filters' triangle responses summed over the
    cells. ``window`` is a (1, size, size) buffer; a window without contrast codes to zero.
    """
    fields, patch, cell_of, n_cells, contrast = v1
    peak = 0.0
    for a in range(size):
        for b in range(size):
            peak = max(peak, abs(image[r + a, c + b]))
    scale = 1.0 / peak if peak > 0.0 else 0.0
    for a in range(size):
        for b in range(size):
            window[0, a, b] = image[r + a, c + b] * scale
    out[:] = 0.0
    pooled_code(window, fields, patch, cell_of, n_cells, contrast, out)
    norm = np.sqrt(np.dot(out[0], out[0]))
    if norm > 0.0:
        out[0] /= norm


@njit(cache=True)
def candidate_cosines32(it32, w_norm, x, out):
    """IT's cosines to a dense x, one matrix-vector product (BLAS) in float32 (about 1e-7 relative; half the
    memory read): ``it32`` = (W32, neurons), float32 copies of the rows ``neurons`` of the weights W, whose norms
    are ``w_norm``. ``out[neurons[i]]`` receives their cosines and every other neuron's reads 0: in training all
    neurons are passed; at test time those that may win (an IT neuron that never fired cannot, with
    ``exclude_unfired``), so that the product costs what the fired neurons do."""
    W32, neurons = it32
    dots = W32 @ x.astype(np.float32)
    x_norm = np.sqrt(np.dot(x, x))
    out[:] = 0.0
    for i in range(neurons.shape[0]):
        out[neurons[i]] = kernels.cosine(float(dots[i]), w_norm[neurons[i]], x_norm)


@njit(cache=True)
def adapt_moments(code, moments, seen, schedule):
    """IT's input adaptation, in training: the amnesic mean and variance of each input of a V1 ``code`` (1-D).

    The amnesic average of Eq. 3.18 (chapter 3), with IT's plasticity
    schedule over ``seen``, the codes averaged so far: ``mean += Phi (x -
    mean)``, then ``var <- (1 - Phi) var + Phi (x - mean)**2``, the diagonal of
    :class:`cortexdev.plasticity.AmnesicMeanCovariance`'s rule; each input's
    scale is its standard deviation plus :data:`SCALE_FLOOR` times their mean.
    A zero code (a window without contrast) is silent and changes nothing.
    """
    if np.dot(code, code) == 0.0:
        return
    seen[0] += 1
    phi = phi_scalar(float(seen[0]), schedule[0], schedule[1], schedule[2], schedule[3])
    mean, var, scale = moments[0], moments[1], moments[2]
    total = 0.0
    for i in range(code.shape[0]):
        mean[i] += phi * (code[i] - mean[i])
        d = code[i] - mean[i]
        var[i] = (1.0 - phi) * var[i] + phi * d * d
        scale[i] = np.sqrt(var[i])
        total += scale[i]
    floor = SCALE_FLOOR * total / code.shape[0]
    for i in range(code.shape[0]):
        scale[i] += floor


@njit(cache=True)
def standardize(code, moments):
    """``code`` (1-D) in place: ``(code - mean) / scale`` (:func:`adapt_moments`), scaled to unit length.

    A zero code stays zero (a window without contrast is silent), and so does an input of zero scale (no
    variation seen yet).
    """
    if np.dot(code, code) == 0.0:
        return
    mean, scale = moments[0], moments[2]
    for i in range(code.shape[0]):
        code[i] = (code[i] - mean[i]) / scale[i] if scale[i] > 0.0 else 0.0
    norm = np.sqrt(np.dot(code, code))
    if norm > 0.0:
        code /= norm


# ------------------------------------------------------------- area steps
@njit(cache=True, inline="always")
def compete(area, bottom, top, separate, candidates, out):
    """An area's pre-response (``out``, Eq. 4.10 or Eq. 5.4-5.5 literal) and its top-1 winner among candidates."""
    if separate:
        kernels.mix_separate(bottom, top, area.alpha, candidates, out)
    else:
        kernels.mix(bottom, top, area.alpha, out)
    kernels.nonlinearity(out, area.g_slope, area.g_centre)
    return kernels.first_max(out, candidates)


@njit(cache=True)
def type_gate_candidates(T2, ages2, npp, it_top_down, ages_it, pulvinar, share, own, gated):
    """Mark the pulvinar window's V2 neurons that may win a stimulus of the imposed type; False if none may.

    IT neuron j stands for the imposed type to the degree ``own[j]`` of its
    top-down pre-response to the imposed TM (``it_top_down``; 0 while it has
    never fired). A V2 neuron's synapses from IT (its top-down weights past
    the ``npp`` PP ones) name the types it has served; it may win if at
    least ``share`` of their weight comes from IT neurons of the imposed
    type, weighted by ``own``, or if it has none (never fired, or only in a
    first iteration, before IT responded).
    """
    for j in range(own.shape[0]):
        own[j] = it_top_down[j] if ages_it[j] > 1 else 0.0
    found = False
    for i in range(T2.shape[0]):
        gated[i] = False
        if not pulvinar[i]:
            continue
        if ages2[i] <= 1:
            gated[i] = True
        else:
            total = 0.0
            mine = 0.0
            for j in range(own.shape[0]):
                v = T2[i, npp + j]
                if v != 0.0:
                    total += v
                    mine += v * own[j]
            gated[i] = total == 0.0 or mine >= share * total
        found = found or gated[i]
    return found


@njit(cache=True)
def _cut_column(area, j):
    """Clear the synapses from neuron j upstream (column j of the bottom-up weights), refreshing the norms."""
    W = area.bottom_up
    for i in range(W.shape[0]):
        if W[i, j] != 0.0:
            W[i, j] = 0.0
            area.bottom_norms[i] = np.sqrt(np.dot(W[i], W[i]))


@njit(cache=True)
def _v2_winner(v2, pp, it, b4, work, it_work, pulvinar, cls, wiring, now, last_fired):
    """V2's winner in training: inside the pulvinar window (type gate), or the global top-1; then recruitment."""
    if wiring.pulvinar_winner == WINDOW_WINNER:
        mixed = work.mixed
        kernels.mix(b4, work.top, v2.alpha, mixed)
        kernels.nonlinearity(mixed, v2.g_slope, v2.g_centre)
        winner = kernels.first_max(mixed, pulvinar)
        if wiring.type_gate > 0.0:
            it_top, own = it_work.top, it_work.mixed  # IT's work arrays are free until IT's step
            kernels.one_hot_cosine(it.top_down, it.top_norms, cls, it_top)
            npp = pp.bottom_up.shape[0]
            if type_gate_candidates(v2.top_down, v2.ages, npp, it_top, it.ages, pulvinar, wiring.type_gate, own,
                                    work.gated):
                winner = kernels.first_max(mixed, work.gated)
    else:
        winner = kernels.first_max(work.post, work.everyone)
    if now >= wiring.hood_samples:
        winner, recruited = kernels.recruit_idle(
            winner, b4, wiring.recruit_below, pulvinar, last_fired, now, wiring.idle_samples
        )
        if recruited:  # it starts anew: it copies its window, and the synapses that named its old pairs go
            v2.ages[winner] = 1
            _cut_column(pp, winner)
            if not wiring.it_pooled:  # an IT reading V1 has no synapses from V2
                _cut_column(it, winner)
    return winner


@njit(cache=True)
def v2_step(v2, pp, it, windows, x_norms, z2, b4, pulvinar, cls, wiring, now, traces, flat, y2, work, it_work,
            templates, t_norms):
    """V2 in one training iteration (Eq. 5.1-5.7): compete under the pulvinar, learn, send the winner on.

    On return ``y2`` holds the top-1 response alone (Eq. 5.6), ``b4`` the
    firing neurons' new bottom-up cosines; returns the winner.
    """
    n2 = b4.shape[0]
    post, firing = work.post, work.firing
    kernels.sparse_cosine(v2.top_down, v2.top_norms, z2, work.top)
    compete(v2, b4, work.top, wiring.separate, work.everyone, post)
    for i in range(n2):
        post[i] = (1.0 - wiring.gamma_v2) * post[i] + (wiring.gamma_v2 if pulvinar[i] else 0.0)
    winner = _v2_winner(v2, pp, it, b4, work, it_work, pulvinar, cls, wiring, now, traces.v2_last_fired)
    # Lateral excitation: neighbours learn with the winner (§5.7.1) ...
    offsets = wiring.offsets if now < wiring.hood_samples else wiring.winner_only
    kernels.fire_winner(winner, post, offsets, v2.grid, firing, y2)
    if wiring.v2_shared:  # the winner learns its depth's template
        v2.bottom_up[winner] = templates[winner % v2.grid[2]]
        v2.bottom_norms[winner] = t_norms[winner % v2.grid[2]]
    kernels.hebbian_update(v2, windows, work.rows, z2, True, y2, firing)
    if wiring.v2_shared:
        share_template(v2, winner, windows, x_norms, templates, t_norms, firing, b4, traces.v2_last_fired, now)
    else:
        _refresh_v2_bottom_up(v2.bottom_up, v2.bottom_norms, windows, x_norms, v2.grid[2], firing, b4)
    for i in range(n2):
        if firing[i]:
            traces.v2_last_fired[i] = now
            traces.v2_crs[i] += y2[i] * flat
    # ... but the representation sent on is the top-1 winner alone (Eq. 5.6).
    y_winner = y2[winner]
    y2[:] = 0.0
    y2[winner] = y_winner
    return winner


@njit(cache=True)
def premotor_step(area, x, index, separate, recruit_below, match_below, offsets, crs, counts, flat, y, work):
    """PP or IT in one training iteration: bottom-up ``x``, top-down from the imposed motor neuron ``index``.

    ``work.bottom`` holds the bottom-up cosines to ``x`` on entry (the
    caller computes them) and on return, the firing neurons' refreshed after
    they learned. Compete (recruiting an unfired neuron when the winner does
    not stand for the imposed motor, or, with ``match_below`` > 0, when its
    bottom-up cosine is below it), fire with the neighbours of ``offsets``,
    learn (Eq. 5.7); ``y`` receives the response.
    """
    n = area.bottom_up.shape[0]
    top, post, firing, motor = work.top, work.post, work.firing, work.motor
    kernels.one_hot_cosine(area.top_down, area.top_norms, index, top)
    winner = compete(area, work.bottom, top, separate, work.everyone, post)
    winner = kernels.recruit_unfired(winner, top, post, area.ages, recruit_below)
    if match_below > 0.0 and area.ages[winner] > 1:
        winner = kernels.recruit_unfired(winner, work.bottom, post, area.ages, match_below)
    kernels.fire_winner(winner, post, offsets, area.grid, firing, y)
    motor[:] = 0.0
    motor[index] = 1.0
    kernels.hebbian_update(area, x.reshape(1, -1), work.rows, motor, True, y, firing)
    x_norm = np.sqrt(np.dot(x, x))
    for j in range(n):
        if firing[j]:
            crs[j] += y[j] * flat
            counts[j, index] += 1
            work.bottom[j] = kernels.cosine(np.dot(area.bottom_up[j], x), area.bottom_norms[j], x_norm)


@njit(cache=True)
def motor_step(area, y_premotor, index, work):
    """PM or TM in training: the teacher imposes neuron ``index`` (y = 1), which learns the pre-motor response."""
    y, firing = work.post, work.firing
    y[:] = 0.0
    firing[:] = False
    y[index], firing[index] = 1.0, True
    kernels.hebbian_update(area, y_premotor.reshape(1, -1), work.rows, work.motor, False, y, firing)


# ------------------------------------------------------------------ loops
@njit(cache=True)
def train(images, stimuli, positions, types, first_sample, areas, wiring, traces):
    """Present each (image, position, type) for ``n_iterations`` network iterations, learning (§5.7).

    ``areas`` is (V2, PP, IT, PM, TM). V2 sees ``images``; the cumulative
    response-weighted stimuli add up ``stimuli``, the same images before any
    preprocessing.
    """
    v2, pp, it, pm, tm = areas
    n2, npp, nit = v2.bottom_up.shape[0], pp.bottom_up.shape[0], it.bottom_up.shape[0]
    depth, n_pos = v2.grid[2], v2.grid[1]
    size = wiring.object_size
    windows = np.empty((n_pos * n_pos, size * size))
    x_norms = np.empty(n_pos * n_pos)
    # Shared templates (wiring.v2_shared): every position's row of a depth holds its template on entry.
    templates, t_norms = v2.bottom_up[:depth].copy(), v2.bottom_norms[:depth].copy()
    work = [scratch(area, np.zeros(area.bottom_up.shape[0], dtype=np.int64)) for area in areas]
    work[0] = scratch(v2, np.arange(n2) // depth)
    b4 = np.empty((1, n2))
    y2, yp, yi = np.zeros(n2), np.zeros(npp), np.zeros(nit)
    z2 = np.zeros(npp + nit)
    pulvinar = np.zeros(n2, dtype=np.bool_)
    window, code = np.zeros((1, size, size)), np.zeros((1, it.bottom_up.shape[1]))
    # IT's weights in float32 for its cosines (candidate_cosines32, every neuron), each row copied again after it learns.
    W32 = it.bottom_up.astype(np.float32) if wiring.it_pooled else np.zeros((1, 1), dtype=np.float32)
    it32 = (W32, np.arange(nit))
    reach = wiring.pulvinar_radius  # 1: the 3 x 3 x depth window of Eq. 5.1
    for s in range(images.shape[0]):
        now = first_sample + s
        pr, pc, cls = positions[s, 0], positions[s, 1], types[s]
        position = pr * n_pos + pc
        hood = now < wiring.hood_samples
        premotor_offsets = wiring.offsets if hood and wiring.hood_all_layers else wiring.winner_only
        windows_of(images[s], size, wiring.center, wiring.normalize, windows)
        window_norms(windows, x_norms)
        if wiring.v2_shared:
            shared_bottom_up(templates, t_norms, windows, x_norms, depth, b4[0])
        else:
            v2_bottom_up_of_windows(v2.bottom_up, v2.bottom_norms, windows, x_norms, depth, b4[0])
        for i in range(n2):
            p = i // depth
            pulvinar[i] = abs(p // n_pos - pr) <= reach and abs(p % n_pos - pc) <= reach  # Eq. 5.1's window
        z2[:] = 0.0
        flat = stimuli[s].ravel()
        coded = -1  # the position whose V1 code IT's cosines hold
        for _ in range(wiring.n_iterations):
            w2 = v2_step(v2, pp, it, windows, x_norms, z2, b4[0], pulvinar, cls, wiring, now, traces, flat, y2,
                         work[0], work[2], templates, t_norms)
            kernels.sparse_cosine(pp.bottom_up, pp.bottom_norms, y2, work[1].bottom)
            premotor_step(pp, y2, position, wiring.separate, wiring.premotor_recruit_below, 0.0, premotor_offsets,
                          traces.pp_crs, traces.pp_class_counts, flat, yp, work[1])
            if wiring.it_pooled:  # IT reads the window V2 attends, coded by V1
                p = w2 // depth
                if p != coded:
                    attended_code(stimuli[s], p // n_pos, p % n_pos, size, wiring.v1, window, code)
                    if wiring.it_standardize:  # IT adapts to the codes it sees, then reads this one standardised
                        adapt_moments(code[0], wiring.it_moments, wiring.it_seen, it.schedule)
                        standardize(code[0], wiring.it_moments)
                    candidate_cosines32(it32, it.bottom_norms, code[0], work[2].bottom)
                    coded = p
                premotor_step(it, code[0], cls, wiring.separate, wiring.premotor_recruit_below, wiring.it_recruit_below,
                              premotor_offsets, traces.it_crs, traces.it_class_counts, flat, yi, work[2])
                for j in range(nit):
                    if work[2].firing[j]:
                        W32[j] = it.bottom_up[j]
            else:
                kernels.sparse_cosine(it.bottom_up, it.bottom_norms, y2, work[2].bottom)
                premotor_step(it, y2, cls, wiring.separate, wiring.premotor_recruit_below, 0.0, premotor_offsets,
                              traces.it_crs, traces.it_class_counts, flat, yi, work[2])
            motor_step(pm, yp, position, work[3])
            motor_step(tm, yi, cls, work[4])
            z2[:npp] = wiring.pp_gain * yp
            z2[npp:] = yi
    if wiring.v2_shared:
        broadcast_templates(v2, templates, t_norms)
