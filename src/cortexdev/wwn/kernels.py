"""Compiled cortex computations of the Where-What Network (§5.6-5.7).

One stimulus at a time: each presentation's competitions depend on the
weights the previous one left. The learning rule and the competition are the
in-place layer's own kernels (``cortexdev.layers``); this module only wires
them: V2 -> PP/IT -> PM/TM, with V2's top-down input the PP and IT responses
of the previous iteration.

Neuron grids are C-ordered (``(r * cols + c) * depth + d``), so V2 neuron i
sits at position ``i // depth`` and reads that position's window.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cortexdev.layers import _learn_row, first_max, spread_row

WINDOW_WINNER, GLOBAL_WINNER = 0, 1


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


@njit(cache=True, fastmath=True)
def v2_bottom_up(image, W, w_norm, size, depth, center, out):
    """V2-L4 pre-responses (Eq. 5.2) of one image: the cosine of each neuron with its window.

    Reads the windows in place from the image. With centring,
    ``w . (x - m) = w . x - m sum(w)`` and ``|x - m|^2 = |x|^2 - size^2 m^2``.
    """
    n_pos = image.shape[0] - size + 1
    k = size * size
    for r in range(n_pos):
        for c in range(n_pos):
            total = 0.0
            squares = 0.0
            for a in range(size):
                for b in range(size):
                    v = image[r + a, c + b]
                    total += v
                    squares += v * v
            mean = total / k if center else 0.0
            x_norm = np.sqrt(max(squares - k * mean * mean, 0.0))
            for d in range(depth):
                i = (r * n_pos + c) * depth + d
                if w_norm[i] == 0.0 or x_norm == 0.0:
                    out[i] = 0.0
                    continue
                w = W[i]
                dot = 0.0
                w_sum = 0.0
                for a in range(size):
                    row = image[r + a, c : c + size]
                    base = a * size
                    for b in range(size):
                        dot += w[base + b] * row[b]
                        w_sum += w[base + b]
                out[i] = (dot - mean * w_sum) / (w_norm[i] * x_norm)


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
def _norms(W, out):
    for i in range(W.shape[0]):
        out[i] = np.sqrt(np.dot(W[i], W[i]))


@njit(cache=True)
def _sparse_cosine(W, w_norm, y, out):
    """out[i] = cos(W[i], y) using only the non-zero entries of y (responses are sparse)."""
    nz = np.flatnonzero(y)
    y_norm = np.sqrt(np.dot(y, y))
    for i in range(W.shape[0]):
        if w_norm[i] == 0.0 or y_norm == 0.0:
            out[i] = 0.0
        else:
            s = 0.0
            for j in nz:
                s += W[i, j] * y[j]
            out[i] = s / (w_norm[i] * y_norm)


@njit(cache=True)
def _one_hot_cosine(T, t_norm, index, out):
    """out[i] = cos(T[i], e_index): the top-down pre-response to an imposed motor (Eq. 5.3)."""
    for i in range(T.shape[0]):
        out[i] = T[i, index] / t_norm[i] if t_norm[i] > 0.0 else 0.0


@njit(cache=True)
def _compete_area(bottom_up, top_down, alpha, separate, candidates, out):
    """An area's competition; returns the winner, ``out`` holds the response before top-1.

    Mixed (Eq. 4.10, the in-place layer's rule): out = alpha b + (1 - alpha) t,
    then top-1. Separate (Eq. 5.4-5.5 read literally): top-1 of L4 and of
    L2/3 first, then mixed, then top-1 again.
    """
    if not separate:
        for i in range(out.shape[0]):
            out[i] = alpha * bottom_up[i] + (1.0 - alpha) * top_down[i]
        return first_max(out, candidates)
    out[:] = 0.0
    i4 = first_max(bottom_up, candidates)
    i23 = first_max(top_down, candidates)
    out[i4] += alpha * bottom_up[i4]
    out[i23] += (1.0 - alpha) * top_down[i23]
    return first_max(out, candidates)


@njit(cache=True)
def _recruit_unfired(winner, top_down, response, ages, below):
    """A pre-motor winner that does not stand for the imposed motor (top-down match below ``below``) gives way to
    the unfired neuron (age 1) of best response; with none left, or ``below = 0``, the winner stays."""
    if top_down[winner] >= below:
        return winner
    fresh = -1
    for j in range(ages.shape[0]):
        if ages[j] == 1 and (fresh < 0 or response[j] > response[fresh]):
            fresh = j
    return winner if fresh < 0 else fresh


@njit(cache=True)
def _type_gate(T2, ages2, npp, it_top_down, ages_it, pulvinar, share, own, gated):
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
def _fire(winner, response, offsets, grid, firing, y):
    """The winner and its grid neighbours with a positive response fire with that response."""
    firing[:] = False
    y[:] = 0.0
    spread_row(winner, offsets, grid, firing)
    for i in range(response.shape[0]):
        if firing[i] and (i == winner or response[i] > 0.0):
            y[i] = response[i]
        else:
            firing[i] = False


@njit(cache=True)
def _cut_column(W, j, w_norm):
    """Clear column j of W (the synapses from one neuron), refreshing the norms of the rows that had one."""
    for i in range(W.shape[0]):
        if W[i, j] != 0.0:
            W[i, j] = 0.0
            w_norm[i] = np.sqrt(np.dot(W[i], W[i]))


@njit(cache=True)
def _refresh(W, firing, w_norm):
    for i in range(W.shape[0]):
        if firing[i]:
            w_norm[i] = np.sqrt(np.dot(W[i], W[i]))


@njit(cache=True)
def train_kernel(
    images, stimuli, positions, types, first_sample, hood_samples, hood_all_layers,
    object_size, center, normalize, pulvinar_winner, separate, alpha_v2, gamma_v2, alpha_pp, alpha_it, n_iterations,
    offsets, single, schedule,
    W2, T2, a2, grid2, Wp, Tp, ap, gridp, Wi, Ti, ai, gridi, Wm, Tm, am, Wt, Tt, at,
    crs2, crsp, crsi, class_p, class_i, recruit_below, idle_samples, last2, premotor_recruit_below,
    type_gate, pp_gain,
):
    """Present each (image, position, type) for ``n_iterations`` network iterations, learning (§5.7).

    V2 sees ``images``; the cumulative response-weighted stimuli add up
    ``stimuli``, the same images before any preprocessing.

    ``last2`` holds the presentation at which each V2 neuron last fired.
    After the neighbourhood phase, when the winner under the pulvinar matches
    its window below ``recruit_below`` (bottom-up cosine), an idle neuron of
    the pulvinar window (silent for more than ``idle_samples`` presentations;
    the best bottom-up match among them) wins instead and starts anew: age 1,
    so it copies its window, and no synapses onto PP and IT.
    ``recruit_below = 0`` never recruits. In PP and IT, a winner whose
    top-down match to the imposed motor is below ``premotor_recruit_below``
    gives way to an unfired neuron while one is left.

    With ``type_gate > 0`` the winner under the pulvinar is the best of the
    window's neurons of the imposed type (:func:`_type_gate`). V2's top-down
    input is ``[pp_gain * PP response, IT response]``.
    """
    n2, npp, nit, nm, nt = W2.shape[0], Wp.shape[0], Wi.shape[0], Wm.shape[0], Wt.shape[0]
    depth = grid2[2]
    n_pos = grid2[1]
    rows2 = np.arange(n2) // depth
    shared_p = np.zeros(npp, dtype=np.int64)
    shared_i = np.zeros(nit, dtype=np.int64)
    shared_m = np.zeros(nm, dtype=np.int64)
    shared_t = np.zeros(nt, dtype=np.int64)
    win = np.empty((n_pos * n_pos, object_size * object_size))
    n4, n23 = np.empty(n2), np.empty(n2)
    npb, npt, nib, nitd = np.empty(npp), np.empty(npp), np.empty(nit), np.empty(nit)
    _norms(W2, n4)
    _norms(T2, n23)
    _norms(Wp, npb)
    _norms(Tp, npt)
    _norms(Wi, nib)
    _norms(Ti, nitd)
    b4, b23, mixed, post, y2, out2 = np.empty(n2), np.empty(n2), np.empty(n2), np.empty(n2), np.empty(n2), np.zeros(n2)
    f2 = np.zeros(n2, dtype=np.bool_)
    bp, tp, postp, yp = np.empty(npp), np.empty(npp), np.empty(npp), np.empty(npp)
    fp = np.zeros(npp, dtype=np.bool_)
    bi, ti, posti, yi = np.empty(nit), np.empty(nit), np.empty(nit), np.empty(nit)
    fi = np.zeros(nit, dtype=np.bool_)
    ym, fm = np.zeros(nm), np.zeros(nm, dtype=np.bool_)
    yt, ft = np.zeros(nt), np.zeros(nt, dtype=np.bool_)
    pm_in, tm_in = np.zeros(Tp.shape[1]), np.zeros(Ti.shape[1])
    z2 = np.zeros(npp + nit)
    pulvinar = np.zeros(n2, dtype=np.bool_)
    all2 = np.ones(n2, dtype=np.bool_)
    allp = np.ones(npp, dtype=np.bool_)
    alli = np.ones(nit, dtype=np.bool_)
    empty_z = np.zeros(0)
    gated = np.zeros(n2, dtype=np.bool_)
    own = np.zeros(nit)
    for s in range(images.shape[0]):
        image = images[s]
        pr, pc, cls = positions[s, 0], positions[s, 1], types[s]
        position = pr * n_pos + pc
        hood = first_sample + s < hood_samples
        windows_of(image, object_size, center, normalize, win)
        v2_bottom_up(image, W2, n4, object_size, depth, center, b4)
        for i in range(n2):
            r, c = rows2[i] // n_pos, rows2[i] % n_pos
            pulvinar[i] = abs(r - pr) <= 1 and abs(c - pc) <= 1  # the 3 x 3 x depth window of Eq. 5.1
        pm_in[:] = 0.0
        pm_in[position] = 1.0
        tm_in[:] = 0.0
        tm_in[cls] = 1.0
        z2[:] = 0.0
        flat = stimuli[s].ravel()
        for _ in range(n_iterations):
            # IT's top-down pre-response to the imposed TM: which IT neurons stand for this type.
            _one_hot_cosine(Ti, nitd, cls, ti)
            # V2: L4 bottom-up, L2/3 top-down from the previous PP/IT responses, and the pulvinar (Eq. 5.1-5.5).
            _sparse_cosine(T2, n23, z2, b23)
            _compete_area(b4, b23, alpha_v2, separate, all2, mixed)
            for i in range(n2):
                post[i] = (1.0 - gamma_v2) * mixed[i] + (gamma_v2 if pulvinar[i] else 0.0)
            if pulvinar_winner == WINDOW_WINNER:
                for i in range(n2):
                    out2[i] = alpha_v2 * b4[i] + (1.0 - alpha_v2) * b23[i]
                winner = first_max(out2, pulvinar)
                if type_gate > 0.0 and _type_gate(T2, a2, npp, ti, ai, pulvinar, type_gate, own, gated):
                    winner = first_max(out2, gated)
            else:
                winner = first_max(post, all2)
            now = first_sample + s
            if not hood and b4[winner] < recruit_below:
                idle = -1
                for i in range(n2):
                    if pulvinar[i] and now - last2[i] > idle_samples and (idle < 0 or b4[i] > b4[idle]):
                        idle = i
                if idle >= 0:
                    winner = idle
                    a2[idle] = 1
                    _cut_column(Wp, idle, npb)
                    _cut_column(Wi, idle, nib)
            # Lateral excitation: neighbours learn with the winner (§5.7.1) ...
            _fire(winner, post, offsets if hood else single, grid2, f2, y2)
            for i in range(n2):
                if f2[i]:
                    last2[i] = now
            _learn_row(win, rows2, z2, True, W2, T2, a2, y2, f2, schedule)
            _refresh(W2, f2, n4)
            _refresh(T2, f2, n23)
            for i in range(n2):
                if f2[i]:
                    nx = np.sqrt(np.dot(win[rows2[i]], win[rows2[i]]))
                    b4[i] = np.dot(W2[i], win[rows2[i]]) / (n4[i] * nx) if n4[i] > 0.0 and nx > 0.0 else 0.0
                    crs2[i] += y2[i] * flat
            # ... but the cortex's representation sent on is the top-1 winner alone (Eq. 5.6).
            y2_winner = y2[winner]
            y2[:] = 0.0
            y2[winner] = y2_winner
            # PP and IT: bottom-up from V2, top-down from the imposed PM / TM (gamma = 0).
            _sparse_cosine(Wp, npb, y2, bp)
            _one_hot_cosine(Tp, npt, position, tp)
            wp = _recruit_unfired(_compete_area(bp, tp, alpha_pp, separate, allp, postp), tp, postp, ap, premotor_recruit_below)
            _fire(wp, postp, offsets if hood and hood_all_layers else single, gridp, fp, yp)
            _sparse_cosine(Wi, nib, y2, bi)
            wi = _recruit_unfired(_compete_area(bi, ti, alpha_it, separate, alli, posti), ti, posti, ai, premotor_recruit_below)
            _fire(wi, posti, offsets if hood and hood_all_layers else single, gridi, fi, yi)
            _learn_row(y2.reshape(1, -1), shared_p, pm_in, True, Wp, Tp, ap, yp, fp, schedule)
            _learn_row(y2.reshape(1, -1), shared_i, tm_in, True, Wi, Ti, ai, yi, fi, schedule)
            _refresh(Wp, fp, npb)
            _refresh(Tp, fp, npt)
            _refresh(Wi, fi, nib)
            _refresh(Ti, fi, nitd)
            for j in range(npp):
                if fp[j]:
                    crsp[j] += yp[j] * flat
                    class_p[j, position] += 1
            for j in range(nit):
                if fi[j]:
                    crsi[j] += yi[j] * flat
                    class_i[j, cls] += 1
            # PM and TM: the teacher imposes the motor; its neuron learns the pre-motor response.
            ym[:] = 0.0
            fm[:] = False
            ym[position], fm[position] = 1.0, True
            yt[:] = 0.0
            ft[:] = False
            yt[cls], ft[cls] = 1.0, True
            _learn_row(yp.reshape(1, -1), shared_m, empty_z, False, Wm, Tm, am, ym, fm, schedule)
            _learn_row(yi.reshape(1, -1), shared_t, empty_z, False, Wt, Tt, at, yt, ft, schedule)
            z2[:npp] = pp_gain * yp
            z2[npp:] = yi


@njit(cache=True)
def predict_kernel(
    bottom_up, given_positions, given_types, separate, alpha_v2, alpha_pp, alpha_it, n_iterations, pp_gain,
    W2, T2, cand2, Wp, Tp, candp, Wi, Ti, candi, Wm, candm, Wt, candt, out_positions, out_types, out_v2,
):
    """Test-time iterations (no pulvinar, no learning) from the V2-L4 pre-responses ``bottom_up``.

    ``given_positions[s] >= 0`` imposes PM (position-based attention),
    ``given_types[s] >= 0`` imposes TM (object-based attention); -1 is free viewing.
    """
    n2, npp, nit = W2.shape[0], Wp.shape[0], Wi.shape[0]
    n23, npb, npt, nib, nitd = np.empty(n2), np.empty(npp), np.empty(npp), np.empty(nit), np.empty(nit)
    nm, nt = np.empty(Wm.shape[0]), np.empty(Wt.shape[0])
    _norms(T2, n23)
    _norms(Wp, npb)
    _norms(Tp, npt)
    _norms(Wi, nib)
    _norms(Ti, nitd)
    _norms(Wm, nm)
    _norms(Wt, nt)
    b23, post = np.empty(n2), np.empty(n2)
    y2, yp, yi = np.zeros(n2), np.zeros(npp), np.zeros(nit)
    bp, tp, postp = np.empty(npp), np.zeros(npp), np.empty(npp)
    bi, ti, posti = np.empty(nit), np.zeros(nit), np.empty(nit)
    pm, tm = np.empty(Wm.shape[0]), np.empty(Wt.shape[0])
    z2 = np.zeros(npp + nit)
    for s in range(bottom_up.shape[0]):
        b4 = bottom_up[s]
        z2[:] = 0.0
        tp[:] = 0.0
        ti[:] = 0.0
        if given_positions[s] >= 0:
            _one_hot_cosine(Tp, npt, given_positions[s], tp)
        if given_types[s] >= 0:
            _one_hot_cosine(Ti, nitd, given_types[s], ti)
        for _ in range(n_iterations):
            _sparse_cosine(T2, n23, z2, b23)
            w2 = _compete_area(b4, b23, alpha_v2, separate, cand2, post)
            y2[:] = 0.0
            y2[w2] = post[w2]
            _sparse_cosine(Wp, npb, y2, bp)
            wp = _compete_area(bp, tp, alpha_pp, separate, candp, postp)
            yp[:] = 0.0
            yp[wp] = postp[wp]
            _sparse_cosine(Wi, nib, y2, bi)
            wi = _compete_area(bi, ti, alpha_it, separate, candi, posti)
            yi[:] = 0.0
            yi[wi] = posti[wi]
            z2[:npp] = pp_gain * yp
            z2[npp:] = yi
        _sparse_cosine(Wm, nm, yp, pm)
        _sparse_cosine(Wt, nt, yi, tm)
        out_v2[s] = w2
        out_positions[s] = first_max(pm, candm)
        out_types[s] = first_max(tm, candt)
