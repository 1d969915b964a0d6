"""The check :func:`cortexdev.io.load` runs on a loaded Where-What Network before it is returned."""

from __future__ import annotations

import numbers

import numpy as np

from cortexdev._checks import MAX_COUNT, check_array, check_int, check_learner, has_learned, is_int
from cortexdev.layers import InPlaceLayer

__all__ = ["check_network_state"]


def check_network_state(net) -> None:
    """ValueError/TypeError unless the network's parameters are valid and the areas and traces fit them (:func:`cortexdev.io.load`).

    Checks the parameters, the neighbourhood against V2's grid and the
    sizes of the grids (as :meth:`InPlaceLayer._check_state` does) and,
    once trained: ``v2_``,
    ``pp_``, ``it_``, ``pm_``, ``tm_`` initialised InPlaceLayers of the
    grid, ``n_inputs`` and ``n_top`` the network builds them with (from
    n_types, input_size, object_size, v2_depth, pp_grid, it_grid);
    ``v2_crs_``, ``pp_crs_``, ``it_crs_`` finite float64 (area size,
    input_size**2); ``pp_class_counts_`` int64 (PP size, positions) and
    ``it_class_counts_`` int64 (IT size, n_types), >= 0;
    ``n_samples_seen_`` an int >= 0; where present (older files lack
    them) ``v2_last_fired_`` int64 (V2 size,) in [-1, n_samples_seen_ - 1],
    ``surround_sigma_`` in [0, input_size**2] (a wider blur is flat over
    the image), ``pp_feedback_gain_`` in [0, 1], ``pulvinar_radius_`` an
    int in [0, positions - 1] and ``v2_shared_`` a bool, True only when
    every position's V2 weights of a depth are that depth's one template;
    ``it_standardize_`` a bool, True only with ``it_input="pooled"`` and then
    with ``it_input_moments_`` finite float64 (3, IT's inputs), the variances
    and scales >= 0, and ``it_inputs_seen_`` int64 (1,) >= 0.
    """
    sizes = (net.input_size, net.object_size, net.v2_depth)
    if all(is_int(size) and size >= 1 for size in sizes) and net.input_size >= net.object_size:
        InPlaceLayer(grid=(net.n_positions, net.n_positions, net.v2_depth), neighbourhood=net.neighbourhood)._check_state()
    for grid in (net.pp_grid, net.it_grid):  # their sizes, as the areas will be built
        if isinstance(grid, (tuple, list)):
            InPlaceLayer(grid=tuple(grid) + (1,))._check_state()
    net._check_params()
    if not has_learned(net, "v2_", "the network", " (it is not trained)"):
        return
    state = vars(net)
    for name, spec in net._layer_specs().items():
        layer = state.get(name)
        check_learner(name, layer, InPlaceLayer)
        if "ages_" not in vars(layer):
            raise ValueError(f"{name} must be initialised, but it holds no weights")
        want = (InPlaceLayer(**spec).grid_shape, spec["n_inputs"], spec["n_top"])
        got = (layer.grid_shape, layer.n_inputs, layer.n_top)
        if got != want:
            raise ValueError(f"{name} must have (grid, n_inputs, n_top) = {want} for these parameters, got {got}")
    pixels, n_pos = net.input_size**2, net.n_positions
    n_v2, n_pp, n_it = net.v2_.n_neurons, net.pp_.n_neurons, net.it_.n_neurons
    for name, rows in (("v2_crs_", n_v2), ("pp_crs_", n_pp), ("it_crs_", n_it)):
        check_array(name, state.get(name), np.float64, (rows, pixels))
    check_array("pp_class_counts_", state.get("pp_class_counts_"), np.int64, (n_pp, n_pos * n_pos), low=0, high=MAX_COUNT)
    check_array("it_class_counts_", state.get("it_class_counts_"), np.int64, (n_it, net.n_types), low=0, high=MAX_COUNT)
    seen = check_int("n_samples_seen_", state.get("n_samples_seen_"))
    if "v2_last_fired_" in state:
        check_array("v2_last_fired_", net.v2_last_fired_, np.int64, (n_v2,), low=-1, high=max(seen - 1, -1))
    for name, high in (("surround_sigma_", float(pixels)), ("pp_feedback_gain_", 1.0)):
        value = state.get(name, 0.0)
        if isinstance(value, bool) or not isinstance(value, numbers.Real) or not 0.0 <= value <= high:
            raise ValueError(f"{name} must be a number in [0, {high:g}], got {value!r}")
    if "pulvinar_radius_" in state:
        check_int("pulvinar_radius_", state["pulvinar_radius_"], high=n_pos - 1)
    shared = state.get("v2_shared_", False)
    if not isinstance(shared, (bool, np.bool_)):
        raise TypeError(f"v2_shared_ must be True or False, got {type(shared).__name__} {shared!r}")
    if shared:
        W = net.v2_.bottom_up_
        if not np.array_equal(W, W[np.arange(len(W)) % net.v2_depth]):
            raise ValueError("v2_shared_ is True, but V2's weights differ between positions of a depth: each depth "
                             "must hold one template at every position")
    standardize = state.get("it_standardize_", False)
    if not isinstance(standardize, (bool, np.bool_)):
        raise TypeError(f"it_standardize_ must be True or False, got {type(standardize).__name__} {standardize!r}")
    if standardize:
        if net.it_input != "pooled":
            raise ValueError(f"it_standardize_ is True, but IT reads {net.it_input!r}: only a pooled V1 code is standardised")
        moments = check_array("it_input_moments_", state.get("it_input_moments_"), np.float64, (3, net.it_.n_inputs))
        if moments[1:].min(initial=0.0) < 0.0:
            raise ValueError("it_input_moments_ must hold variances and scales >= 0 in its rows 1 and 2, got a negative one")
        check_array("it_inputs_seen_", state.get("it_inputs_seen_"), np.int64, (1,), low=0, high=MAX_COUNT)
