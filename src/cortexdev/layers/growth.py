"""Growth and read-out of a supervised in-place layer: neurons recruited where the network errs, a population read-out.

Two additions to Alg. 1, each with a switch back to the dissertation's rule
in the networks that use them (:class:`cortexdev.pathway.SensorimotorPathway`):

**Recruitment by error and fair share** (``recruit="fair"``; the dissertation:
the first samples become the neurons, §4.7.1). Layer 2 starts empty. Per
training sample of class c, with every neuron's class the row of largest
weight in its tied top-down (motor) column:

1. a free neuron is recruited for the sample (bottom-up weights the sample,
   top-down the class, age one update) when the bottom-up winner, the
   neuron that would answer at test time, is of another class; when no
   neuron of class c exists; or when class c holds fewer than its fair
   share of the neurons, ``count[c] * n_classes_seen < n_neurons``;
2. otherwise the layer competes as in Alg. 1 (Eq. 4.10 with the top-down
   cosine, top-k, Eq. 4.11), which with k = 1 and no neighbourhood is the
   best bottom-up match among class c's neurons;
3. once every neuron is in use, a recruit takes the place of the youngest
   neuron of the class that holds the most neurons; that neuron is first
   merged into its nearest neuron of the same class (age-weighted mean of
   the bottom-up weights, ages added, motor weights added), so its part of
   the input space stays covered.

Why: with the first samples as the neurons, a stream whose classes arrive
one task at a time spends every neuron on the first task, and the later
tasks overwrite them (class-incremental Fashion-MNIST, 2 000 neurons: 57 %
against 85 % when the same samples come shuffled, on a validation split of
the training set). Error-driven recruitment puts neurons where the classes
meet; the fair share gives a class met late as many neurons as one met early.

**Population read-out** (``readout_k > 1``; the dissertation: the top-1
winner and its grid neighbours fire at test time). The ``readout_k`` best
bottom-up matches fire with ``exp(sharpness (c_i - c_max))`` and each votes
for its class with its top-down column, normalised to length one.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from cortexdev.layers.kernels import compete_row, cosine, first_max, hebbian_update, mix_value, nonlinearity

__all__ = ["neuron_classes", "tied_growth", "population_response", "class_votes"]


@njit(cache=True)
def neuron_classes(W3, n_used, out):
    """out[i] = the motor row of largest weight in column i of W3 (first on ties), -1 for a zero or unused column."""
    n_motor = W3.shape[0]
    for i in range(out.shape[0]):
        out[i] = -1
        if i >= n_used:
            continue
        best = 0.0
        for j in range(n_motor):
            if W3[j, i] > best:
                best = W3[j, i]
                out[i] = j


@njit(cache=True)
def _merge_youngest(layer2, W3, owner, count, scratch):
    """Free one neuron of the most populous class: merge its youngest into its nearest same-class neuron. Returns it."""
    W2, ages = layer2.bottom_up, layer2.ages
    big = 0
    for q in range(count.shape[0]):
        if count[q] > count[big]:
            big = q
    victim = -1
    for i in range(W2.shape[0]):
        if owner[i] == big and (victim < 0 or ages[i] < ages[victim]):
            victim = i
    if count[big] > 1:
        scratch[:] = W2 @ W2[victim]
        nearest, best = -1, -2.0
        for i in range(W2.shape[0]):
            if i != victim and owner[i] == big:
                similarity = cosine(scratch[i], layer2.bottom_norms[i], layer2.bottom_norms[victim])
                if nearest < 0 or similarity > best:
                    nearest, best = i, similarity
        a, b = float(ages[nearest] - 1), float(ages[victim] - 1)
        W2[nearest] = (a * W2[nearest] + b * W2[victim]) / (a + b)
        layer2.bottom_norms[nearest] = np.sqrt(np.dot(W2[nearest], W2[nearest]))
        ages[nearest] += ages[victim] - 1
        W3[:, nearest] += W3[:, victim]
    W3[:, victim] = 0.0
    count[big] -= 1
    return victim


@njit(cache=True)
def tied_growth(layer2, motor, S, labels, n_used, k, offsets):
    """Training with recruitment by error and fair share (module docstring), tied weights; returns the neurons in use.

    ``labels`` are motor indices; layer 2's top-down weights are read from
    the motor's bottom-up weights (Alg. 1's tie), so the caller copies
    ``motor.bottom_up.T`` into layer 2 afterwards. Neurons in use are always
    the first ``n_used``. An all-zero sample is skipped (nothing to learn).
    Layer 2's training responses live one sample at a time (no (S, n) array).
    """
    n, n_motor = layer2.bottom_up.shape[0], motor.bottom_up.shape[0]
    W2, W3 = layer2.bottom_up, motor.bottom_up
    owner = np.empty(n, dtype=np.int64)
    neuron_classes(W3, n_used, owner)
    count = np.zeros(n_motor, dtype=np.int64)
    for i in range(n_used):
        if owner[i] >= 0:
            count[owner[i]] += 1
    rows = np.zeros(n, dtype=np.int64)
    motor_rows = np.zeros(n_motor, dtype=np.int64)
    used = np.zeros(n, dtype=np.bool_)
    used[:n_used] = True
    firing = np.zeros(n, dtype=np.bool_)
    motor_firing = np.zeros(n_motor, dtype=np.bool_)
    z = np.zeros(n_motor)
    bottom, pre, scratch, y = np.zeros(n), np.zeros(n), np.empty(n), np.zeros(n)
    empty = np.zeros(0)
    for t in range(S.shape[0]):
        x = S[t]
        x_norm = np.sqrt(np.dot(x, x))
        if x_norm == 0.0:
            continue
        c = labels[t]
        bottom[:] = 0.0
        y[:] = 0.0
        if n_used > 0:
            bottom[:n_used] = W2[:n_used] @ x
            for i in range(n_used):
                bottom[i] = cosine(bottom[i], layer2.bottom_norms[i], x_norm)
        winner = first_max(bottom, used) if n_used > 0 else -1
        seen = 1 if count[c] == 0 else 0
        for q in range(n_motor):
            if count[q] > 0:
                seen += 1
        recruit = winner < 0 or owner[winner] != c or count[c] * seen < n
        firing[:] = False
        if recruit:
            j = n_used
            if n_used < n:
                n_used += 1
                used[j] = True
            else:
                j = _merge_youngest(layer2, W3, owner, count, scratch)
            W2[j] = x
            layer2.bottom_norms[j] = x_norm
            layer2.ages[j] = 2
            owner[j] = c
            count[c] += 1
            y[j] = 1.0
        else:
            for i in range(n_used):
                column = 0.0
                for q in range(n_motor):
                    column += W3[q, i] * W3[q, i]
                top = W3[c, i] / np.sqrt(column) if column > 0.0 else 0.0
                pre[i] = mix_value(bottom[i], top, layer2.alpha)
            nonlinearity(pre[:n_used], layer2.g_slope, layer2.g_centre)
            compete_row(pre, k, offsets, layer2.grid, used, firing)
            for i in range(n):
                if firing[i]:
                    y[i] = pre[i]
            hebbian_update(layer2, x.reshape(1, -1), rows, empty, False, y, firing)
        z[:] = 0.0
        z[c] = 1.0
        motor_firing[:] = False
        motor_firing[c] = True
        hebbian_update(motor, y.reshape(1, -1), motor_rows, empty, False, z, motor_firing)
    return n_used


@njit(cache=True)
def population_response(C, x_norms, n_used, k, sharpness, out):
    """Testing responses: per row of bottom-up cosines C (S, n), the top-k of the first ``n_used`` neurons fire
    with ``exp(sharpness (c_i - c_max))``; a zero input (x_norms 0) leaves its row zero. out must be zero."""
    candidates = np.zeros(C.shape[1], dtype=np.bool_)
    for t in range(C.shape[0]):
        if x_norms[t] == 0.0 or n_used == 0:
            continue
        candidates[:] = False
        candidates[:n_used] = True
        top = -np.inf
        for _ in range(min(k, n_used)):
            best = first_max(C[t], candidates)
            candidates[best] = False
            if top == -np.inf:
                top = C[t, best]
            out[t, best] = np.exp(sharpness * (C[t, best] - top))


def class_votes(Y, W3) -> np.ndarray:
    """Population read-out (S, n_motor): each firing neuron votes with its top-down column of W3, normalised."""
    norms = np.linalg.norm(W3, axis=0)
    columns = np.divide(W3, norms, out=np.zeros_like(W3), where=norms > 0)
    return Y @ columns.T
