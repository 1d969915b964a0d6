"""The Where-What Network (chapter 5): V2, PP, IT, PM, TM and the pulvinar, wired from in-place layers."""

from __future__ import annotations

import functools
import numbers
from dataclasses import dataclass

import numpy as np
from skimage.filters import gaussian
from sklearn.base import BaseEstimator

from cortexdev._checks import check_finite_scale, check_schedule, check_unit_interval, is_int, unchanged_on_error
from cortexdev.io import register
from cortexdev.layers import InPlaceLayer, neighbourhood_offsets
from cortexdev.layers import kernels as layer_kernels
from cortexdev.pathway.pooled import PooledCoder
from cortexdev.wwn import kernels, recall
from cortexdev.wwn.blocks import batched_bottom_up
from cortexdev.wwn.state import check_network_state

__all__ = ["WhereWhatNetwork", "WhereWhatPrediction", "WhereWhatResponse"]

RECRUIT_DEFAULT = 0.6
"""Default ``recruit_below``, chosen by leaving out one training photograph at a time (docs/benchmarks.md)."""
PREMOTOR_RECRUIT_DEFAULT = 0.5
"""Default ``premotor_recruit_below``; 0.3 and 0.5 gave identical networks in the leave-one-out validation."""
TYPE_GATE_DEFAULT = 0.5
"""Default ``type_gate``, chosen by leaving out one training photograph at a time (docs/benchmarks.md)."""
PP_FEEDBACK_DEFAULT = 0.5
"""Default ``pp_feedback_gain``, chosen by leaving out one training photograph at a time (docs/benchmarks.md)."""
SURROUND_DEFAULT = 5.0
"""Default ``surround_sigma`` (px), chosen by leaving out one training photograph at a time (docs/benchmarks.md)."""
IT_INPUT_DEFAULT = "pooled"
"""Default ``it_input``, chosen by leaving out one training photograph and a fifth of the training instances (docs/benchmarks.md)."""
IT_K_DEFAULT = 1
"""Default ``it_k``, chosen by leaving out one training photograph and a fifth of the training instances (docs/benchmarks.md)."""
PULVINAR_RADIUS_DEFAULT = 0
"""Default ``pulvinar_radius``: the object's position alone, chosen with ``v2_shared`` on both tasks' validation (docs/benchmarks.md)."""
V2_SHARED_DEFAULT = True
"""Default ``v2_shared``, chosen with ``pulvinar_radius=0`` by the validation on the paper task and on Fashion-MNIST (docs/benchmarks.md)."""
IT_RECRUIT_DEFAULT = 0.8
"""Default ``it_recruit_below``, chosen with ``it_standardize`` by leaving out one training photograph and a fifth of the
training instances (docs/benchmarks.md); 0.9 was chosen for the codes read as they are."""
IT_SEARCH_DEFAULT = 8
"""Default ``it_search``: V2's places that IT's match chooses the attended window among at test time, chosen on
both tasks' validation (docs/design-notes.md)."""
IT_SEARCH_BELOW_DEFAULT = 0.7
"""Default ``it_search_below``: IT searches where its best match to V2's window is below this (1: always); chosen
with ``it_search`` and ``it_standardize`` on both tasks' validation (docs/design-notes.md); 0.9 for raw codes."""
IT_SEARCH_V2_WEIGHT_DEFAULT = 0.25
"""Default ``it_search_v2_weight``: V2's share in the score of a place IT's search weighs, chosen on both tasks'
validation (docs/design-notes.md, "it_standardize")."""
IT_STANDARDIZE_DEFAULT = True
"""Default ``it_standardize``, chosen on both tasks' validation (docs/benchmarks.md, "Issue 17: IT adapts to its input")."""
IT_GRID_DEFAULT = (40, 40)
"""Default ``it_grid``: 1 600 IT neurons, chosen with ``it_standardize`` by leaving out one training photograph and a
fifth of the training instances (docs/benchmarks.md, "Issue 17: an IT of 1 600 neurons"); the dissertation's is 20 x 20."""
IT_INPUTS = ("v2", "pooled")
_V1_PATCH, _V1_FILTERS = 5, 32
"""The V1 bank IT reads with ``it_input="pooled"``: :func:`cortexdev.pathway.pooled.small_filter_bank`'s default."""
_CHUNK = 256
"""Images per block of the batched V2 bottom-up products (keeps the temporaries small)."""
_PULVINAR_WINNERS = {"window": kernels.WINDOW_WINNER, "global": kernels.GLOBAL_WINNER}
_HOOD_LAYERS = ("v2", "all")
_COMPETITIONS = ("mixed", "separate")


MAX_ITERATIONS = 1000
"""Largest ``n_iterations`` (the dissertation runs 3; more only makes a run slower)."""


@dataclass(frozen=True)
class WhereWhatPrediction:
    """The motors' answer: PM gives ``positions`` (N, 2) as (row, col), TM gives ``types`` (N,).

    ``v2_winners`` (N,) is the V2 neuron that won the last iteration, the
    attended feature: it sits at position ``v2_winners // v2_depth`` of the
    V2 grid (row-major), depth ``v2_winners % v2_depth``.
    """

    positions: np.ndarray
    types: np.ndarray
    v2_winners: np.ndarray


@dataclass(frozen=True)
class WhereWhatResponse(WhereWhatPrediction):
    """A :class:`WhereWhatPrediction` with each area's pre-responses per image (:meth:`WhereWhatNetwork.respond`).

    ``v2`` (N, n_v2), ``pp`` (N, n_pp), ``it`` (N, n_it): the last
    iteration's mixed pre-responses, grids C-ordered as the areas' (V2:
    position-major, depth last); ``pm`` (N, positions**2), ``tm`` (N, n_types).
    """

    v2: np.ndarray
    pp: np.ndarray
    it: np.ndarray
    pm: np.ndarray
    tm: np.ndarray


@register
class WhereWhatNetwork(BaseEstimator):
    """Where-What Network: attention and recognition as the motors of one developing network (§5.3-5.7).

    V2 (L4 + L2/3, a grid of positions x ``v2_depth``) sees the image through
    local receptive fields, one ``object_size`` window per position (stagger
    1); PP ("where") and IT ("what") are globally connected to V2 and receive
    top-down input from the position motor PM and the type motor TM. During
    training the teacher imposes PM, TM and the pulvinar (Eq. 5.1); at test
    time the motors are computed, and imposing one of them is top-down
    attention: position-based (PM given, what is there?) or object-based (TM
    given, where is it?). Every area is an :class:`InPlaceLayer` built with
    the rule the network runs (``v2_``, ``pp_``, ``it_``, ``pm_``, ``tm_``),
    and learning is Eq. 5.7 with each neuron's amnesic rate.

    Eq. 5.5 weights L4 by its alpha; the layers weight the top-down input by
    theirs, so area alpha = 1 - ``alpha_*`` (converted once, here). The
    evidence behind each default is in ``docs/design-notes.md``
    ("Where-What Network"), one section per parameter.

    Parameters
    ----------
    n_types : int
        Object types (TM neurons).
    input_size, object_size : int
        Image side (40) and object/receptive-field side (21); there are
        ``input_size - object_size + 1`` positions per axis (20).
    v2_depth : int
        V2 neurons per position (3).
    pp_grid : (rows, cols)
        PP's neuron grid (20 x 20).
    it_grid : (rows, cols)
        IT's neuron grid: a capacity, of which recruitment (``it_recruit_below``)
        uses what the types' variation asks for. Default 40 x 40 (1 600
        neurons), a change from the dissertation's 20 x 20: in validation on
        held-out training instances (30 epochs) Fashion-MNIST went from
        86.30 % with 400 neurons to 86.78 % with 800, 87.17 % with 1 200 and
        88.28 % with 1 600 (the MNIST-subset folders, 160 training digits a
        class, from 93.01 % to 92.47 %); the paper task's five objects use 9
        of them either way, with the same scores (docs/benchmarks.md, "Issue
        17: an IT of 1 600 neurons"). At test time IT's cosines are computed for
        the neurons that fired alone (with ``exclude_unfired``), so an IT that
        recruited few costs little. Before ``it_standardize``, more IT
        neurons did not help.
    alpha_v2, alpha_pp, alpha_it : float in [0, 1]
        Weight of L4 (bottom-up) against L2/3 (top-down) in Eq. 5.5: 0.75 in
        V2, 0.25 in PP and IT.
    gamma_v2 : float in [0, 1]
        Weight of the pulvinar in V2's post-response (Eq. 5.5), 0.75.
    n_iterations : int
        Network iterations per stimulus (3), so that top-down from PP/IT reaches V2.
    neighbourhood : tuple
        Box of neighbours that learn with a winner during the first
        ``neighbourhood_samples`` presentations (3 x 3 x 1, §5.7.1).
    neighbourhood_samples : int or None
        Presentations with neighbourhood updates; None is one epoch of the
        task, ``n_types`` x positions.
    neighbourhood_layers : {"v2", "all"}
        Where neighbours learn: V2 only (default), or every area (the literal reading).
    init : {"uniform", "normal", "zeros", "gaussian"}
        Initial weights, replaced at a neuron's first update. "gaussian" is
        §5.7.1's pattern-free template for V2's bottom-up weights
        (:class:`InPlaceLayer`), the other weights uniform. "zeros" leaves
        every unfired neuron tied at 0, so PP and IT never recruit a second neuron.
    g_slope, g_centre : float
        The sigmoid g of Eq. 4.10 on every area's pre-response,
        ``1 / (1 + exp(-g_slope (u - g_centre)))``; ``g_slope=0`` (default) is the identity.
    exclude_unfired : bool
        Neurons that never fired in training (age 1) cannot win at test time (default True).
    center_windows : bool
        Mean-centre each window before the cosine (default True).
    normalize_windows : bool
        Scale each centred window to unit length before it enters V2's
        learning rule (default True); the pre-response is a cosine either way.
    pulvinar_winner : {"window", "global"}
        "window" (default): under the pulvinar the V2 winner is the best mixed
        pre-response inside the pulvinar window; "global": Eq. 5.4-5.5 read
        literally, a global top-1 of the post-response.
    pulvinar_radius : int >= 0
        The pulvinar window in training (Eq. 5.1): V2's winner lies within
        this many positions of the object's along each axis. 1 is the
        dissertation's 3 x 3 window; 0 (default), an addition, keeps the
        winner on the object's position, so that what V2 learns is centred
        on the object: a shared template learned 1 px off is 1 px off at
        every position (with ``v2_shared`` and radius 1 the paper task's
        error was 1.04 px, with radius 0 0.06 px, in validation). A network
        keeps the radius it was first trained with (``pulvinar_radius_``);
        files saved before the option load with 1.
    competition : {"mixed", "separate"}
        "mixed" (default): each area mixes its L4 and L2/3 pre-responses, then
        takes the top-1 (Eq. 4.10); "separate": Eq. 5.4-5.5 read literally,
        top-1 of L4 and of L2/3 apart, then mixed.
    recruit_below : float in [0, 1]
        Recruitment of idle V2 neurons, an addition (0 turns it off): after
        the neighbourhood phase, when the winner under the pulvinar matches its
        window (bottom-up cosine) below this value, an idle neuron of the
        window wins instead and starts anew (age 1, synapses onto PP and IT
        cleared). Default 0.6.
    idle_samples : int or None
        Presentations without firing after which a V2 neuron is idle; None is
        one epoch of the task.
    premotor_recruit_below : float in [0, 1]
        Recruitment in PP and IT, an addition (0 turns it off): a winner whose
        top-down match to the imposed motor is below this value gives way to
        an unfired neuron while one is left. Default 0.5.
    type_gate : float in [0, 1]
        Type-pure V2 neurons, an addition (0 turns it off): under the pulvinar
        the V2 winner is the best of the window's neurons that draw at least
        this share of their IT synapse weight from IT neurons of the imposed
        type (:func:`cortexdev.wwn.kernels.type_gate_candidates`). Default 0.5;
        it applies with ``pulvinar_winner="window"``.
    pp_feedback_gain : float in [0, 1]
        The gain of PP's response in V2's top-down input, against 1 for IT's,
        an addition (1 is Eq. 5.3 as written). Default 0.5. A network keeps
        the gain it was first trained with (``pp_feedback_gain_``).
    surround_sigma : float >= 0
        A centre-surround (LGN) stage in front of V2, an addition (0 turns it
        off): V2 sees each image minus its Gaussian blur of this width (px);
        callers pass raw images. Default 5. A network keeps the width it was
        first trained with (``surround_sigma_``).
    v2_shared : bool
        V2's bottom-up weights are ``v2_depth`` templates shared by every
        position, an addition (False is the dissertation: a template per
        neuron). Neuron (r, c, d) reads template d at its window, so a
        template learns from every presentation wherever the object is,
        instead of from the few at its own position; the winner's update is
        its template's, the other neurons of its depth take the template's
        age, and a neighbour's bottom-up update is not kept (top-down weights,
        V2's L2/3, stay each neuron's own). Default True, with
        ``pulvinar_radius=0``: in validation on held-out training instances
        the pair cut Fashion-MNIST's position error from 1.69 px to 0.47 px
        (72.1 % to 76.4 % recognised) and the paper task's from 0.70 px to
        0.06 px (docs/benchmarks.md, "Issue 17: a pulvinar of one
        position"). A network keeps the setting it was first trained with
        (``v2_shared_``); files saved before the option load unshared.
    it_input : {"pooled", "v2"}
        What IT ("what") reads bottom-up, an addition ("v2" is Eq. 5.3: V2's
        response). "pooled" (default): the pooled V1 code of the window that
        V2's winner attends (its position, ``object_size`` square) of the raw
        image, the code of :class:`cortexdev.pathway.pooled.PooledCoder`
        (32 developed 5 x 5 filters, triangle code, 6 x 6 cells: 1 152
        inputs), scaled to unit length (:func:`cortexdev.wwn.kernels.attended_code`).
        In training the winner lies in the pulvinar window. The default was
        chosen with ``cortexdev wwn-validate`` on the training photographs and
        training instances (docs/benchmarks.md, "Issue 17").
    it_k : int >= 1
        IT neurons that fire at test time (a population read-out; 1 is the
        dissertation's top-1): the ``it_k`` best of IT's mixed pre-responses
        respond, and TM reads the population (each TM neuron's cosine with
        it); training stays top-1. Default 1: the validation that chose
        ``it_input`` found 5 worse than 1 (docs/benchmarks.md, "Issue 17").
    it_recruit_below : float in [0, 1]
        With ``it_input="pooled"``, recruitment by match in IT, an addition
        (0 turns it off): an IT winner whose bottom-up cosine to the code is
        below this value gives way to an unfired neuron while one is left, so
        that a class varying within itself gets several IT neurons. Default
        0.8, chosen with ``it_standardize`` between 0.8 and 0.9 by the same
        validation (86.35 % against 86.03 % at 30 epochs, 85.1 % either way
        at 5); without ``it_standardize``, 0.9 was chosen among 0.8, 0.9 and
        0.95.
    it_search_v2_weight : float in [0, 1]
        With ``it_search`` > 1: a place's score in IT's search is IT's best
        mixed pre-response to its window plus this times V2's best
        pre-response there (0: IT's match alone), so that V2's evidence that
        an object is there counts beside IT's that it is a known one. Default
        0.25, a test-time setting chosen among 0, 0.125, 0.25, 0.375, 0.5, 1
        and 2 in validation with ``it_standardize``: Fashion-MNIST 86.30 % /
        0.279 px to 86.65 % / 0.170 px at 30 epochs, 85.06 % to 85.33 % at 5,
        the paper task 99.98 % either way (docs/design-notes.md,
        "it_standardize"). Files saved before it load with 0.
    it_standardize : bool
        With ``it_input="pooled"``, an addition (False: IT reads each code as
        V1 gives it): IT adapts to its input. In training, each attended
        code updates the amnesic mean and variance of every one of its
        inputs (the amnesic average of chapter 3, with IT's schedule), and
        IT learns and matches the code standardised by them (minus the mean,
        over the standard deviation plus the inputs' mean standard deviation,
        scaled to unit length), at test time with the moments training left
        (:func:`cortexdev.wwn.kernels.adapt_moments`). The inputs that every
        garment drives alike stop dominating IT's cosines, and those that tell
        garments apart count. Default True: in validation on held-out training
        instances Fashion-MNIST went from 85.12 % to 86.35 % at 30 epochs and
        from 83.96 % to 85.08 % at 5 (the paper task 100 % and 99.98 %),
        with ``it_recruit_below`` and ``it_search_below`` chosen anew
        (docs/benchmarks.md, "Issue 17: IT adapts to its input");
        ``it_standardize=False, it_recruit_below=0.9, it_search_below=0.9,
        it_search_v2_weight=0`` is the network before.
        A network keeps the setting it was first trained with
        (``it_standardize_``, moments ``it_input_moments_``); files saved
        before the option load without it.
    it_search : int >= 1
        With ``it_input="pooled"``, at test time, an addition (1: V2's winner
        alone chooses the attended window, as in the dissertation): in an
        iteration where IT does not know the window of V2's winner
        (``it_search_below``), V2's ``it_search`` best positions, each more
        than one position from the others, are coded by V1, and attention
        goes to the one whose window IT matches best (IT's mixed
        pre-response, so that a given type looks for itself); V2's best
        neuron there is its winner.
        What V2's templates miss in a cluttered background, IT's finer code
        can still tell (:func:`cortexdev.wwn.recall.search_candidates`).
        Training is unchanged (the pulvinar places V2's winner), so the
        setting may be changed on a trained network. Files saved before it
        load with 1. Default 8: in validation on held-out training instances
        (30 epochs) Fashion-MNIST went from 83.59 % / 0.39 px at 1 to
        85.17 % / 0.21 px, and the paper task (5 epochs) from 99.67 % /
        0.057 px to 100 % / 0.006 px; 16 added 0.1 point at twice the cost
        (docs/design-notes.md, "it_search and it_search_below").
    it_search_below : float in [0, 1]
        With ``it_search`` > 1: IT searches only where it does not know V2's
        window, that is where its best bottom-up cosine to that window's code
        is below this (1: always; a window that IT knows as well stays
        attended, and costs one code instead of ``it_search``). Default 0.7,
        with ``it_standardize`` (whose cosines are lower than the raw codes'):
        in validation it recognised within 0.05 points of searching always
        (Fashion-MNIST 86.30 % against 86.35 % at 30 epochs, 85.06 % against
        85.08 % at 5; the paper task 99.98 % either way) in about 0.6 times
        the time. For raw codes 0.9 was chosen the same way.
    schedule : AmnesicSchedule or None
        Plasticity schedule (None: t1=20, t2=200, c=2, r=2000).
    random_state : int or None
        Seeds the initial weights.

    Images must be finite with every |value| <= 1e75
    (``cortexdev._checks.MAX_MAGNITUDE``); a rejected call changes nothing.

    Examples
    --------
    >>> from cortexdev.data import paper_objects, natural_images, where_what_stimuli
    >>> objects, masks, names = paper_objects(with_masks=True)
    >>> X, P, T = where_what_stimuli(objects, natural_images("train"), masks=masks, rng=0)
    >>> net = WhereWhatNetwork(n_types=5, random_state=0).partial_fit(X, P, T)
    >>> pred = net.predict(X[:10])
    >>> pred.positions.shape, pred.types.shape
    ((10, 2), (10,))
    """

    def __init__(
        self,
        n_types=5,
        input_size=40,
        object_size=21,
        v2_depth=3,
        pp_grid=(20, 20),
        it_grid=IT_GRID_DEFAULT,
        alpha_v2=0.75,
        gamma_v2=0.75,
        alpha_pp=0.25,
        alpha_it=0.25,
        n_iterations=3,
        neighbourhood=(3, 3, 1),
        neighbourhood_samples=None,
        neighbourhood_layers="v2",
        init="uniform",
        g_slope=0.0,
        g_centre=0.5,
        exclude_unfired=True,
        center_windows=True,
        normalize_windows=True,
        pulvinar_winner="window",
        pulvinar_radius=PULVINAR_RADIUS_DEFAULT,
        competition="mixed",
        recruit_below=RECRUIT_DEFAULT,
        idle_samples=None,
        premotor_recruit_below=PREMOTOR_RECRUIT_DEFAULT,
        type_gate=TYPE_GATE_DEFAULT,
        pp_feedback_gain=PP_FEEDBACK_DEFAULT,
        surround_sigma=SURROUND_DEFAULT,
        v2_shared=V2_SHARED_DEFAULT,
        it_input=IT_INPUT_DEFAULT,
        it_k=IT_K_DEFAULT,
        it_recruit_below=IT_RECRUIT_DEFAULT,
        it_search=IT_SEARCH_DEFAULT,
        it_search_below=IT_SEARCH_BELOW_DEFAULT,
        it_search_v2_weight=IT_SEARCH_V2_WEIGHT_DEFAULT,
        it_standardize=IT_STANDARDIZE_DEFAULT,
        schedule=None,
        random_state=None,
    ):
        self.n_types = n_types
        self.input_size = input_size
        self.object_size = object_size
        self.v2_depth = v2_depth
        self.pp_grid = pp_grid
        self.it_grid = it_grid
        self.alpha_v2 = alpha_v2
        self.gamma_v2 = gamma_v2
        self.alpha_pp = alpha_pp
        self.alpha_it = alpha_it
        self.n_iterations = n_iterations
        self.neighbourhood = neighbourhood
        self.neighbourhood_samples = neighbourhood_samples
        self.neighbourhood_layers = neighbourhood_layers
        self.init = init
        self.g_slope = g_slope
        self.g_centre = g_centre
        self.exclude_unfired = exclude_unfired
        self.center_windows = center_windows
        self.normalize_windows = normalize_windows
        self.pulvinar_winner = pulvinar_winner
        self.pulvinar_radius = pulvinar_radius
        self.competition = competition
        self.recruit_below = recruit_below
        self.idle_samples = idle_samples
        self.premotor_recruit_below = premotor_recruit_below
        self.type_gate = type_gate
        self.pp_feedback_gain = pp_feedback_gain
        self.surround_sigma = surround_sigma
        self.v2_shared = v2_shared
        self.it_input = it_input
        self.it_k = it_k
        self.it_recruit_below = it_recruit_below
        self.it_search = it_search
        self.it_search_below = it_search_below
        self.it_search_v2_weight = it_search_v2_weight
        self.it_standardize = it_standardize
        self.schedule = schedule
        self.random_state = random_state

    # ------------------------------------------------------------------ sizes
    _params_before_saved = {"type_gate": 0.0, "pp_feedback_gain": 1.0, "it_input": "v2", "it_k": 1, "it_recruit_below": 0.0,
                            "v2_shared": False, "pulvinar_radius": 1, "it_search": 1,
                            "it_search_below": 1.0, "it_standardize": False,
                            "it_search_v2_weight": 0.0}
    """The values of parameters added later, for files saved before them (see :func:`cortexdev.io.load`)."""

    @property
    def n_positions(self) -> int:
        """Positions per axis."""
        return self.input_size - self.object_size + 1

    def _check_params(self, built: bool = True) -> None:
        """ValueError/TypeError unless the parameters are valid (and, with ``built``, fit the areas already built)."""

        def integer(name, low):
            value = getattr(self, name)
            if not is_int(value) or value < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")

        for name, low in (("n_types", 1), ("object_size", 1), ("v2_depth", 1), ("n_iterations", 1), ("it_k", 1),
                          ("pulvinar_radius", 0), ("it_search", 1)):
            integer(name, low)
        integer("input_size", self.object_size)
        if self.it_search > self.n_positions**2:
            raise ValueError(f"it_search must be at most the {self.n_positions**2} positions of a "
                             f"{self.input_size} x {self.input_size} image, got {self.it_search!r}")
        for name in (
            "alpha_v2", "gamma_v2", "alpha_pp", "alpha_it", "recruit_below", "premotor_recruit_below", "type_gate",
            "pp_feedback_gain", "it_recruit_below", "it_search_below", "it_search_v2_weight",
        ):
            check_unit_interval(name, getattr(self, name))
        if not isinstance(self.v2_shared, (bool, np.bool_)):
            raise TypeError(f"v2_shared must be True or False, got {type(self.v2_shared).__name__} {self.v2_shared!r}")
        if not isinstance(self.it_standardize, (bool, np.bool_)):
            raise TypeError(f"it_standardize must be True or False, got {type(self.it_standardize).__name__} "
                            f"{self.it_standardize!r}")
        if not isinstance(self.it_input, str) or self.it_input not in IT_INPUTS:
            raise ValueError(f"it_input must be one of {IT_INPUTS}, got {self.it_input!r}")
        if self.it_input == "pooled" and self.object_size < _V1_PATCH:
            raise ValueError(f"it_input='pooled' codes windows with {_V1_PATCH} x {_V1_PATCH} filters, but object_size "
                             f"is {self.object_size}: use it_input='v2' or object_size >= {_V1_PATCH}")
        sigma = self.surround_sigma
        if isinstance(sigma, bool) or not isinstance(sigma, numbers.Real) or not 0.0 <= sigma < np.inf:
            raise ValueError(f"surround_sigma must be a finite number >= 0 (0: no centre-surround stage), got {sigma!r}")
        for name in ("pp_grid", "it_grid"):
            grid = getattr(self, name)
            if not isinstance(grid, (tuple, list)) or len(grid) != 2 or any(
                not is_int(g) or g < 1 for g in grid
            ):
                raise ValueError(f"{name} must be two positive integers (rows, cols), got {grid!r}")
        if self.pulvinar_winner not in _PULVINAR_WINNERS:
            raise ValueError(f"pulvinar_winner must be one of {tuple(_PULVINAR_WINNERS)}, got {self.pulvinar_winner!r}")
        if self.competition not in _COMPETITIONS:
            raise ValueError(f"competition must be one of {_COMPETITIONS}, got {self.competition!r}")
        if self.neighbourhood_layers not in _HOOD_LAYERS:
            raise ValueError(f"neighbourhood_layers must be one of {_HOOD_LAYERS}, got {self.neighbourhood_layers!r}")
        if self.neighbourhood_samples is not None:
            integer("neighbourhood_samples", 0)
        if self.idle_samples is not None:
            integer("idle_samples", 0)
        if self.n_iterations > MAX_ITERATIONS:
            raise ValueError(f"n_iterations must be at most {MAX_ITERATIONS} (each is a full pass of every area "
                             f"per sample), got {self.n_iterations!r}")
        check_schedule(self.schedule)
        neighbourhood_offsets(self.neighbourhood)
        specs = self._layer_specs()  # the areas' own checks (init, g)
        if built and "v2_" in vars(self):  # trained: the sizes are those the areas were built with until fit() builds anew
            for name, spec in specs.items():
                layer = vars(self).get(name)
                built = None if layer is None else (tuple(layer.grid), layer.n_inputs, layer.n_top)
                if built is not None and built != (tuple(spec["grid"]), spec["n_inputs"], spec["n_top"]):
                    raise ValueError(
                        f"the parameters ask area {name.rstrip('_')} for grid {tuple(spec['grid'])}, {spec['n_inputs']} "
                        f"inputs and {spec['n_top']} top-down lines, but it was built with {built[0]}, {built[1]} and "
                        f"{built[2]} (a size changed by set_params after training): fit() builds the network anew")
            crs = vars(self).get("v2_crs_")
            if crs is not None and crs.shape[1:] != (self.input_size**2,):
                raise ValueError(f"input_size={self.input_size}, but the network was trained on "
                                 f"{int(round(np.sqrt(crs.shape[1])))}-pixel images: fit() builds the network anew")

    def _layer_specs(self) -> dict:
        """Each area's InPlaceLayer parameters: the rule the network runs, in the layers' alpha convention."""
        n_pos, s2 = self.n_positions, self.object_size**2
        n_v2 = n_pos * n_pos * self.v2_depth
        n_pp, n_it = int(np.prod(self.pp_grid)), int(np.prod(self.it_grid))
        premotor_hood = self.neighbourhood if self.neighbourhood_layers == "all" else None
        others = "uniform" if self.init == "gaussian" else self.init
        g = dict(k=1, schedule=self.schedule, g_slope=self.g_slope, g_centre=self.g_centre)
        specs = {
            "v2_": dict(grid=(n_pos, n_pos, self.v2_depth), n_inputs=s2, n_top=n_pp + n_it, alpha=1.0 - self.alpha_v2,
                        neighbourhood=self.neighbourhood, init=self.init, **g),
            "pp_": dict(grid=tuple(self.pp_grid) + (1,), n_inputs=n_v2, n_top=n_pos * n_pos, alpha=1.0 - self.alpha_pp,
                        neighbourhood=premotor_hood, init=others, **g),
            "it_": dict(grid=tuple(self.it_grid) + (1,), n_inputs=self._it_inputs(), n_top=self.n_types, alpha=1.0 - self.alpha_it,
                        neighbourhood=premotor_hood, init=others, **g),
            "pm_": dict(grid=(n_pos, n_pos, 1), n_inputs=n_pp, n_top=0, alpha=0.0, init=others, **g),
            "tm_": dict(grid=(self.n_types, 1, 1), n_inputs=n_it, n_top=0, alpha=0.0, init=others, **g),
        }
        for spec in specs.values():
            InPlaceLayer(**spec)._check_params()
        return specs

    def _it_inputs(self) -> int:
        """IT's bottom-up inputs: V2's neurons, or the length of the attended window's V1 code."""
        if self.it_input == "v2":
            return self.n_positions**2 * self.v2_depth
        cells = min(PooledCoder().grid, self.object_size - _V1_PATCH + 1)
        return cells * cells * _V1_FILTERS

    def _initialize(self) -> None:
        self._check_params()
        rng = np.random.default_rng(self.random_state)
        for name, spec in self._layer_specs().items():
            setattr(self, name, InPlaceLayer(**spec, random_state=int(rng.integers(2**63))).initialize())
        n_pos = self.n_positions
        n_pp, n_it = self.pp_.n_neurons, self.it_.n_neurons
        pixels = self.input_size**2
        self.v2_crs_ = np.zeros((self.v2_.n_neurons, pixels))
        self.pp_crs_ = np.zeros((n_pp, pixels))
        self.it_crs_ = np.zeros((n_it, pixels))
        self.pp_class_counts_ = np.zeros((n_pp, n_pos * n_pos), dtype=np.int64)
        self.it_class_counts_ = np.zeros((n_it, self.n_types), dtype=np.int64)
        self.n_samples_seen_ = 0
        self.surround_sigma_ = float(self.surround_sigma)
        self.pp_feedback_gain_ = float(self.pp_feedback_gain)
        self.v2_shared_ = bool(self.v2_shared)
        self.pulvinar_radius_ = int(self.pulvinar_radius)
        if self.v2_shared_:  # every position starts from its depth's template: the first position's initial weights
            W = self.v2_.bottom_up_
            W[:] = W[np.arange(len(W)) % self.v2_depth]
        self.v2_last_fired_ = np.full(self.v2_.n_neurons, -1, dtype=np.int64)
        self.it_standardize_ = bool(self.it_standardize) and self.it_input == "pooled"
        self.it_input_moments_ = np.zeros((3, self.it_.n_inputs))  # mean, variance, scale (kernels.adapt_moments)
        self.it_inputs_seen_ = np.zeros(1, dtype=np.int64)

    # -------------------------------------------------------------- checking
    def _check_images(self, images) -> np.ndarray:
        images = np.asarray(images)
        if images.dtype == object or not np.issubdtype(images.dtype, np.number):
            raise TypeError(f"images must be numeric, got dtype {images.dtype}")
        images = images.astype(np.float64, copy=False)
        if images.ndim == 2:
            images = images[None]
        shape = (self.input_size, self.input_size)
        if images.ndim != 3 or images.shape[1:] != shape:
            raise ValueError(f"images must have shape (n, {shape[0]}, {shape[1]}), got {images.shape}")
        if len(images) == 0:
            raise ValueError("images is an empty batch (0 images)")
        if not np.all(np.isfinite(images)):
            raise ValueError("images contain NaN or infinity")
        return np.ascontiguousarray(check_finite_scale("images", images))

    def _surround(self, images: np.ndarray) -> np.ndarray:
        """The centre-surround stage: each image minus its Gaussian blur (``surround_sigma_`` px), or the images as they are.

        The blur is scikit-image's (``gaussian``, reflected edges) as the matrix it is: rows and columns
        are each blurred by one (side, side) product (:func:`_blur_operator`), equal to ``gaussian`` to
        rounding and far faster on small images.
        """
        sigma = getattr(self, "surround_sigma_", 0.0)  # saved before the stage existed: none
        if sigma == 0.0:
            return images
        blur = _blur_operator(images.shape[1], sigma)
        return images - blur @ images @ blur.T

    def _pulvinar_radius(self) -> int:
        """The radius the network was first trained with (files saved before the option: Eq. 5.1's 1)."""
        return int(getattr(self, "pulvinar_radius_", 1))

    def _pp_gain(self) -> float:
        """The gain of PP's response in V2's top-down input that the network was trained with (``pp_feedback_gain_``)."""
        return float(getattr(self, "pp_feedback_gain_", 1.0))  # saved before the gain existed: PP at full gain

    def _check_positions(self, positions, n: int) -> np.ndarray:
        positions = np.asarray(positions)
        if positions.ndim == 1 and n == 1:
            positions = positions[None]
        if positions.shape != (n, 2) or not np.issubdtype(positions.dtype, np.integer):
            raise ValueError(f"positions must be integers of shape ({n}, 2) (row, col), got {positions.dtype} {positions.shape}")
        if positions.min() < 0 or positions.max() >= self.n_positions:
            raise ValueError(
                f"positions must lie on the {self.n_positions} x {self.n_positions} grid (0..{self.n_positions - 1}), "
                f"got values in [{positions.min()}, {positions.max()}]"
            )
        return np.ascontiguousarray(positions, dtype=np.int64)

    def _check_types(self, types, n: int) -> np.ndarray:
        types = np.atleast_1d(np.asarray(types))
        if types.shape != (n,) or not np.issubdtype(types.dtype, np.integer):
            raise ValueError(f"types must be integers of shape ({n},), got {types.dtype} {types.shape}")
        if types.min() < 0 or types.max() >= self.n_types:
            raise ValueError(f"types must be in 0..{self.n_types - 1}, got values in [{types.min()}, {types.max()}]")
        return np.ascontiguousarray(types, dtype=np.int64)

    # -------------------------------------------------------------- learning
    def partial_fit(self, images, positions, types) -> "WhereWhatNetwork":
        """Learn from each stimulus in order, the teacher imposing PM, TM and the pulvinar (§5.7).

        Parameters
        ----------
        images : (N, input_size, input_size) float
        positions : (N, 2) int, the object's top-left corner (row, col)
        types : (N,) int
        """
        self._check_params()
        images = self._check_images(images)
        positions = self._check_positions(positions, len(images))
        types = self._check_types(types, len(images))
        if not hasattr(self, "v2_"):
            self._initialize()
        if not hasattr(self, "v2_last_fired_"):  # saved before recruitment existed: nobody idle yet
            self.v2_last_fired_ = np.full(self.v2_.n_neurons, self.n_samples_seen_ - 1, dtype=np.int64)
        if not hasattr(self, "surround_sigma_"):  # saved before the centre-surround stage existed
            self.surround_sigma_ = 0.0
        areas = tuple(layer.area() for layer in self._areas())
        traces = kernels.Traces(
            self.v2_crs_, self.pp_crs_, self.it_crs_, self.pp_class_counts_, self.it_class_counts_, self.v2_last_fired_
        )
        kernels.train(self._surround(images), images, positions, types, self.n_samples_seen_, areas, self._wiring(), traces)
        self.n_samples_seen_ += len(images)
        return self

    def _check_state(self) -> None:
        """ValueError/TypeError unless the parameters are valid and the areas and traces fit them (:func:`cortexdev.io.load`)."""
        check_network_state(self)

    def _areas(self) -> tuple[InPlaceLayer, ...]:
        return self.v2_, self.pp_, self.it_, self.pm_, self.tm_

    def _wiring(self) -> kernels.Wiring:
        """The network's constants for the kernels."""
        one_epoch = self.n_types * self.n_positions**2
        return kernels.Wiring(
            object_size=int(self.object_size), center=bool(self.center_windows), normalize=bool(self.normalize_windows),
            pulvinar_winner=_PULVINAR_WINNERS[self.pulvinar_winner], pulvinar_radius=self._pulvinar_radius(),
            separate=self.competition == "separate",
            gamma_v2=float(self.gamma_v2), n_iterations=int(self.n_iterations),
            hood_samples=one_epoch if self.neighbourhood_samples is None else int(self.neighbourhood_samples),
            hood_all_layers=self.neighbourhood_layers == "all", recruit_below=float(self.recruit_below),
            idle_samples=one_epoch if self.idle_samples is None else int(self.idle_samples),
            premotor_recruit_below=float(self.premotor_recruit_below), type_gate=float(self.type_gate),
            pp_gain=self._pp_gain(), offsets=neighbourhood_offsets(self.neighbourhood),
            winner_only=neighbourhood_offsets(None), it_pooled=self.it_input == "pooled", it_k=int(self.it_k),
            it_recruit_below=float(self.it_recruit_below) if self.it_input == "pooled" else 0.0,
            v1=_v1_constants(int(self.object_size)) if self.it_input == "pooled" else _NO_V1,
            v2_shared=bool(getattr(self, "v2_shared_", self.v2_shared)),  # saved before the option: not shared
            it_search=int(self.it_search) if self.it_input == "pooled" else 1,
            it_search_below=float(self.it_search_below),
            search_v2_weight=float(self.it_search_v2_weight),
            **self._it_moments(),
        )

    def _it_moments(self) -> dict:
        """IT's input standardisation for the wiring: whether it is on, its moments and their age (zeros when off)."""
        on = bool(getattr(self, "it_standardize_", False))  # saved before the option: off
        if not on:
            return dict(it_standardize=False, it_moments=np.zeros((3, 1)), it_seen=np.zeros(1, dtype=np.int64))
        return dict(it_standardize=True, it_moments=self.it_input_moments_, it_seen=self.it_inputs_seen_)

    def fit(self, images, positions, types, epochs: int = 1) -> "WhereWhatNetwork":
        """Forget everything, then :meth:`partial_fit` ``epochs`` (a positive int) times over the stimuli.

        Every argument is checked before anything is forgotten: a rejected call changes nothing.
        """
        if not is_int(epochs):
            raise TypeError(f"epochs must be an int, got {type(epochs).__name__} {epochs!r}")
        if epochs < 1:
            raise ValueError(f"epochs must be >= 1, got {epochs}")
        self._check_params(built=False)  # fit builds the areas anew
        images = self._check_images(images)
        positions = self._check_positions(positions, len(images))
        types = self._check_types(types, len(images))
        with unchanged_on_error(self):
            for name in [k for k in vars(self) if k.endswith("_") and not k.startswith("_")]:
                delattr(self, name)
            for _ in range(epochs):
                self.partial_fit(images, positions, types)
        return self

    # ------------------------------------------------------------ prediction
    def _check_trained(self) -> None:
        if not hasattr(self, "v2_"):
            raise ValueError("this WhereWhatNetwork is not trained yet: call partial_fit first")
        self._check_params()

    def v2_bottom_up(self, images, chunk: int = _CHUNK) -> np.ndarray:
        """V2-L4 pre-responses (Eq. 5.2) of a batch of raw images, (N, n_v2).

        The images pass the centre-surround stage (``surround_sigma_``) first;
        the cosines are float32 matrix products over the batch
        (:func:`cortexdev.wwn.blocks.batched_bottom_up`), within about 1e-6
        of the float64 ones of :func:`cortexdev.wwn.kernels.v2_bottom_up`,
        which training uses. ``chunk`` images at a time, so the temporaries
        stay small (``chunk`` changes the result only by float32 rounding).
        """
        self._check_trained()
        images = self._check_images(images)
        if not is_int(chunk) or chunk < 1:
            raise ValueError(f"chunk must be a positive integer, got {chunk!r}")
        out = np.empty((len(images), self.v2_.n_neurons))
        for start, block in self._bottom_up_blocks(images, chunk):
            out[start : start + len(block)] = block
        return out

    def _bottom_up_blocks(self, images: np.ndarray, chunk: int):
        """Yield (start, V2-L4 pre-responses of images[start : start + chunk]) for checked images."""
        return batched_bottom_up(images, self.v2_.bottom_up_, self.object_size, self.v2_depth,
                                 bool(self.center_windows), chunk, self._surround)

    def v2_windows(self, images) -> np.ndarray:
        """The window each V2 neuron reads, (N, n_v2, object_size**2), as it learns it.

        After the centre-surround stage, mean-centred (``center_windows``) and
        scaled to unit length (``normalize_windows``). ``net.v2_.pre_response(
        net.v2_windows(images), z)`` is the network's V2 pre-response
        (:meth:`v2_pre_response`); the array is large (3.4 MB an image at the
        paper's sizes), so pass few images.
        """
        self._check_trained()
        images = self._surround(self._check_images(images))
        n_pos, s2 = self.n_positions, self.object_size**2
        windows = np.empty((len(images), n_pos * n_pos, s2))
        for t, image in enumerate(images):
            kernels.windows_of(image, self.object_size, bool(self.center_windows), bool(self.normalize_windows), windows[t])
        return np.repeat(windows, self.v2_depth, axis=1)

    def v2_pre_response(self, images, top_down=None) -> np.ndarray:
        """V2's pre-response as training computes it: Eq. 5.2 and Eq. 5.3 mixed (Eq. 4.10), (N, n_v2).

        ``top_down`` (N, n_pp + n_it) is V2's L2/3 input (the PP response,
        scaled by ``pp_feedback_gain_``, then the IT response); None is silent.
        """
        self._check_trained()
        images = np.ascontiguousarray(self._surround(self._check_images(images)))
        v2 = self.v2_.area()
        bottom = np.empty((len(images), self.v2_.n_neurons))
        kernels.v2_bottom_up(images, v2.bottom_up, v2.bottom_norms, self.object_size, self.v2_depth, bool(self.center_windows), bottom)
        n_top = self.v2_.n_top
        Z = np.zeros((len(bottom), n_top)) if top_down is None else np.asarray(top_down, dtype=np.float64)
        if Z.shape != (len(bottom), n_top) or not np.all(np.isfinite(Z)):
            raise ValueError(f"top_down must be finite numbers of shape ({len(bottom)}, {n_top}), got {Z.shape}")
        check_finite_scale("top_down", Z)
        out, top = np.empty_like(bottom), np.empty(bottom.shape[1])
        candidates = np.ones(bottom.shape[1], dtype=bool)
        for t in range(len(bottom)):
            layer_kernels.sparse_cosine(v2.top_down, v2.top_norms, Z[t], top)
            kernels.compete(v2, bottom[t], top, False, candidates, out[t])
        return out

    def _candidates(self, layer: InPlaceLayer) -> np.ndarray:
        fired = layer.ages_ > 1
        if not self.exclude_unfired or not fired.any():
            return np.ones(layer.n_neurons, dtype=bool)
        return fired

    def predict(self, images, positions=None, types=None) -> WhereWhatPrediction:
        """Free viewing, or top-down attention with a given position (PM) or type (TM).

        Parameters
        ----------
        images : (N, input_size, input_size)
        positions : (N, 2) int, optional
            Impose PM: "what is at this position?" (position-based attention).
        types : (N,) int or int, optional
            Impose TM: "where is this object?" (object-based attention).

        Returns
        -------
        WhereWhatPrediction with ``positions`` (N, 2) from PM and ``types`` (N,) from TM.
        """
        return self._test_time(images, positions, types, keep=False)[0]

    def respond(self, images, positions=None, types=None) -> WhereWhatResponse:
        """:meth:`predict`, with each area's pre-responses: what the maps of attention show.

        The same kernel as :meth:`predict` answers (:func:`cortexdev.wwn.recall.respond`),
        so ``positions``, ``types`` and ``v2_winners`` are :meth:`predict`'s, bit for bit.

        Returns
        -------
        WhereWhatResponse with the prediction's fields and, per image, ``v2``
        (N, n_v2), ``pp`` (N, n_pp) and ``it`` (N, n_it): the mixed
        pre-responses (Eq. 4.10) of the last iteration (with IT reading V1,
        an IT neuron that cannot win, unfired with ``exclude_unfired``, is not
        matched: its bottom-up part reads 0), and ``pm`` (N, positions**2) and
        ``tm`` (N, n_types): those PM and TM answer from.
        """
        prediction, responses = self._test_time(images, positions, types, keep=True)
        return WhereWhatResponse(prediction.positions, prediction.types, prediction.v2_winners, *responses)

    def _test_time(self, images, positions, types, keep: bool):
        """(prediction, the V2, PP, IT, PM, TM pre-responses if ``keep`` else None): the test-time iterations."""
        self._check_trained()
        images = self._check_images(images)
        n = len(images)
        given_p = np.full(n, -1, dtype=np.int64)
        given_t = np.full(n, -1, dtype=np.int64)
        if positions is not None:
            p = self._check_positions(positions, n)
            given_p = p[:, 0] * self.n_positions + p[:, 1]
        if types is not None:
            t = np.broadcast_to(types, (n,)) if np.ndim(types) == 0 else types
            given_t = self._check_types(t, n)
        out_p = np.empty(n, dtype=np.int64)
        out_t = np.empty(n, dtype=np.int64)
        out_v2 = np.empty(n, dtype=np.int64)
        areas = tuple(layer.area() for layer in self._areas())
        candidates = tuple(self._candidates(layer) for layer in self._areas())
        wiring = self._wiring()
        responses = tuple(np.zeros((n, layer.n_neurons)) for layer in self._areas()) if keep else None
        if wiring.it_pooled:  # the float32 products of IT's cosines, over the neurons that may win (kernels.candidate_cosines32)
            neurons = np.flatnonzero(candidates[2])
            fields32, it32 = wiring.v1[0].astype(np.float32), (self.it_.bottom_up_[neurons].astype(np.float32), neurons)
        else:
            fields32, it32 = np.zeros((1, 1), dtype=np.float32), (np.zeros((1, 1), dtype=np.float32), np.zeros(1, dtype=np.int64))
        for start, block in self._bottom_up_blocks(images, _CHUNK):
            part = slice(start, start + len(block))
            args = (block, images[part], given_p[part], given_t[part], areas, candidates, wiring, fields32, it32,
                    out_p[part], out_t[part], out_v2[part])
            if not keep:
                recall.predict(*args)
            else:
                recall.respond(*args, tuple(r[part] for r in responses))
        return WhereWhatPrediction(np.column_stack(np.divmod(out_p, self.n_positions)), out_t, out_v2), responses

    def evaluate(self, images, positions, types) -> dict:
        """Recognition and position error (px) in the three attention modes (§5.8.4)."""
        images = self._check_images(images)
        positions = self._check_positions(positions, len(images))
        types = self._check_types(types, len(images))
        free = self.predict(images)
        where_given = self.predict(images, positions=positions)
        what_given = self.predict(images, types=types)

        def error(pred):
            return float(np.mean(np.linalg.norm(pred.positions - positions, axis=1)))

        return {
            "free": {"recognition": float(np.mean(free.types == types)), "position_error_px": error(free)},
            "position_given": {"recognition": float(np.mean(where_given.types == types))},
            "type_given": {"position_error_px": error(what_given)},
        }


@functools.lru_cache(maxsize=8)
def _blur_operator(side: int, sigma: float) -> np.ndarray:
    """B (side, side) with ``B @ x`` the Gaussian blur of a line x of ``side`` pixels (scikit-image's ``gaussian``,
    ``mode="reflect"``): the filter applied to each unit vector, so ``B @ X @ B.T`` blurs an image X."""
    blur = gaussian(np.eye(side), sigma=(sigma, 0.0), mode="reflect", preserve_range=True)
    blur.setflags(write=False)
    return blur


_NO_V1 = (np.zeros((1, 1)), 1, np.zeros(1, dtype=np.int64), 1, 0.0)
"""The V1 constants' place in the wiring when IT reads V2 (of the types the kernels compile for)."""


@functools.lru_cache(maxsize=4)
def _v1_constants(object_size: int) -> tuple:
    """(fields, patch, cell_of, cells per side, contrast floor): what :class:`PooledCoder` of its default bank
    codes a window of ``object_size`` with (:meth:`PooledCoder.kernel_arguments`)."""
    return PooledCoder(window_size=object_size).kernel_arguments()
