"""The Where-What Network (chapter 5): V2, PP, IT, PM, TM and the pulvinar, wired from in-place layers."""

from __future__ import annotations

import numbers
from dataclasses import dataclass

import numpy as np
from skimage.filters import gaussian
from sklearn.base import BaseEstimator

from cortexdev._checks import is_int
from cortexdev.io import register
from cortexdev.layers import InPlaceLayer, neighbourhood_offsets
from cortexdev.plasticity import AmnesicSchedule
from cortexdev.wwn import kernels

__all__ = ["WhereWhatNetwork", "WhereWhatPrediction"]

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
_CHUNK = 256
"""Images per block of the batched V2 bottom-up products (keeps the temporaries small)."""
_PULVINAR_WINNERS = {"window": kernels.WINDOW_WINNER, "global": kernels.GLOBAL_WINNER}
_HOOD_LAYERS = ("v2", "all")
_COMPETITIONS = ("mixed", "separate")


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
    given, where is it?). Every area is an :class:`InPlaceLayer`; learning is
    Eq. 5.7 with each neuron's amnesic rate.

    Parameters
    ----------
    n_types : int
        Object types (TM neurons).
    input_size, object_size : int
        Image side (40) and object/receptive-field side (21); there are
        ``input_size - object_size + 1`` positions per axis (20).
    v2_depth : int
        V2 neurons per position (3).
    pp_grid, it_grid : (rows, cols)
        PP and IT neuron grids (20 x 20).
    alpha_v2, alpha_pp, alpha_it : float
        Weight of L4 (bottom-up) against L2/3 (top-down) in Eq. 5.5: 0.75 in
        V2, 0.25 in PP and IT.
    gamma_v2 : float
        Weight of the pulvinar in V2's post-response (Eq. 5.5), 0.75.
    n_iterations : int
        Network iterations per stimulus (3), so that top-down from PP/IT
        reaches V2.
    neighbourhood : tuple
        Box of neighbours that learn with a winner during the first
        ``neighbourhood_samples`` presentations (3 x 3 x 1, §5.7.1).
    neighbourhood_samples : int or None
        Presentations with neighbourhood updates; None is one epoch of the
        task, ``n_types`` x positions (2 000).
    neighbourhood_layers : {"v2", "all"}
        Where neighbours learn. "v2" (default): V2 only. "all" is the literal
        reading; in PP/IT a neighbour at age 1 has Phi = 1 and is overwritten
        with the winner's input, mixing classes.
    init : {"uniform", "normal", "zeros"}
        Initial weights (the dissertation: "a gaussian function without any
        specific feature patterns"); replaced at a neuron's first update.
        "zeros" does not work here: every pre-response of an unfired neuron
        is then 0, the lowest index wins every tie, and PP and IT never
        recruit a second neuron (one epoch of the paper task: 1 PP and 1 IT
        neuron fired, against 325 and 5 with "uniform"; chance recognition).
    exclude_unfired : bool
        Neurons that never fired in training (age 1) cannot win at test time
        (default True); False lets their initial weights compete.
    center_windows : bool
        Mean-centre each window before the cosine (default True). Raw positive
        patches all look alike to a cosine, and convergence is several times
        slower.
    normalize_windows : bool
        Scale each (centred) window to unit length before it enters V2's
        learning rule (default True); the text is silent on it. The
        pre-response is a cosine either way, but unnormalised, a neuron's
        weights are an average dominated by its high-contrast samples: on the
        paper task high-contrast objects then claim most V2 neurons and the
        others are recognised less often (10 epochs: 92.3 % unnormalised,
        95.5 % normalised).
    pulvinar_winner : {"window", "global"}
        "window" (default): under the pulvinar the V2 winner is the best
        mixed pre-response inside the pulvinar window. "global": Eq. 5.4-5.5
        read literally, a global top-1 of the post-response, which leaves the
        window's neurons tied at the pulvinar's value. The tie arises only
        with ``competition="separate"``; with "mixed" every window neuron keeps
        its own mixed pre-response under the pulvinar's lift, and the two
        choices pick the same winner.
    competition : {"mixed", "separate"}
        "mixed" (default): each area mixes its L4 and L2/3 pre-responses, then
        takes the top-1 (Eq. 4.10, the in-place layer's own rule), so a
        top-down signal can shift a close bottom-up competition: attention.
        "separate": Eq. 5.4-5.5 read literally, top-1 of L4 and of L2/3 apart,
        then mixed; a top-down winner then beats the bottom-up one only when
        (1 - alpha) t > alpha b, which in V2 (alpha = 0.75) almost never happens.
    recruit_below : float in [0, 1]
        Recruitment of idle V2 neurons, an addition to the dissertation (0
        turns it off). After the neighbourhood phase V2 neurons stop being
        recruited: every one has fired, and a (type, position) pair that no
        neuron fits is served by a neighbour shared with other pairs, a blend
        that fits none of them well, while other neurons win nothing at all.
        With recruitment, when the winner under the pulvinar matches its
        window (bottom-up cosine) below ``recruit_below``, an idle neuron of
        the pulvinar window wins instead and starts anew: age 1, so it copies
        its window, and its synapses onto PP and IT are cleared (they named
        the pairs it used to win). The default, 0.6, was chosen with the
        centre-surround stage on, leaving one training photograph out at a
        time (7 folds, 10 epochs; the test photographs are never used):
        0.5 gave 99.37 % / 0.67 px, 0.6 99.56 % / 0.65 px, 0.7 99.41 % /
        0.66 px and 0.8 99.06 % / 0.73 px. Before the stage existed, one split
        of new crops of the training photographs had picked 0.7.
    idle_samples : int or None
        Presentations without firing after which a V2 neuron is idle; None is
        one epoch of the task, ``n_types`` x positions (2 000).
    premotor_recruit_below : float in [0, 1]
        Recruitment in PP and IT, an addition to the dissertation (0 turns
        it off): while training, a PP (IT) winner whose top-down match to the
        imposed PM (TM) neuron is below this value does not stand for the
        imposed position (type) yet; an unfired neuron of the area, the one
        of best response, wins instead while one is left. Without it, a V2
        neuron that won pairs at two neighbouring positions drives the PP
        neuron of the first to win the second too (its bottom-up match beats
        any unfired neuron's random top-down match), and PM can then name
        only one of the two: after 30 epochs 347 of the 400 PP neurons had
        fired, serving 1.74 positions each. In the leave-one-out validation
        (with ``recruit_below=0.6``) it lowered the position error on all
        seven folds, 0.65 to 0.60 px on average, with recognition 99.51 %
        against 99.56 % without it.
    type_gate : float in [0, 1]
        Type-pure V2 neurons, an addition to the dissertation (0 turns it
        off): while training, under the pulvinar, the V2 winner is the best
        of the window's neurons of the imposed type, those whose synapses from
        IT (the IT part of their top-down weights) draw at least this share
        of their weight from IT neurons that stand for the imposed type (as
        IT's top-down pre-response to the imposed TM says); neurons with no
        synapses from IT qualify, and with no qualifying neuron in the
        window, the window's plain winner wins. Without it, objects that look
        alike share V2 neurons: a neuron that fits one garment at a
        neighbouring position wins another garment's pair and learns it, and
        IT can then name only one of the two. On five Fashion-MNIST garments
        (one left-out training photograph, 10 epochs) 53 % of the V2 neurons
        drew over a tenth of their IT weight from a second type. Leaving out
        each training photograph in turn (7 folds, 10 epochs), free viewing
        recognised 96.46 % of the garments without the gate and 99.76 % with
        it at 0.5 (99.94 % with ``pp_feedback_gain=0.5``); the paper task
        99.51 % and 99.63 %. Stricter, 0.7, placed type-pure neurons off the
        exact positions: 0.73 px against 0.63 px (two folds, a scratch version). It applies
        with ``pulvinar_winner="window"``.
    pp_feedback_gain : float in [0, 1]
        The gain of PP's response in V2's top-down (L2/3) input, against 1
        for IT's, an addition to the dissertation (1 is Eq. 5.3 as written).
        Whenever PM is imposed (in training, and in position-based attention)
        PP's response is about 0.25 b + 0.75 (alpha = 0.25), while IT's in
        free viewing is about 0.25 b: at full gain V2's top-down input says
        "this position" far louder than "this type", and favours the
        neurons that served exactly that position over those of the right
        type beside it. On the garments (7 folds, 10 epochs, with the type
        gate) position given then recognised 99.15 % against 99.76 % free;
        the default 0.5 gave 99.71 % against 99.94 %, the best free viewing
        over both object sets of the gains (1, 0.7, 0.5, 0.3, 0.15) at which
        position given recognises the paper task at least as well as free
        viewing (99.69 % against 99.66 %). A network keeps the gain it was
        first trained with (``pp_feedback_gain_``), because V2's top-down
        weights learn the scaled responses.
    surround_sigma : float
        A centre-surround stage in front of V2, standing for the LGN that
        the dissertation omits, an addition to it (0 turns it off): V2 sees
        each image minus its Gaussian blur of this width (px). Without it the
        step from a pasted object to a flat background is the strongest
        structure in any window that holds part of the object, and smooth
        templates match it far from the object (false matches); after the
        stage a flat region is zero and edges count for what they are. It
        runs inside :meth:`partial_fit` and :meth:`predict`: callers pass raw
        images. The default was chosen on the training photographs alone,
        leaving one out at a time as the test background (7 folds, 10
        epochs): the best free-viewing recognition, among the widths 2, 3,
        4 and 5 px and a few variants (divisive contrast normalisation, a
        blurred centre), of those at which position given recognises at least
        as well as free viewing, type given finds at least as well, and the
        position error is at most 0.7 px (with ``recruit_below=0.7``, then
        the default). 5 px gave 99.41 % / 0.66 px there (3 px: 99.14 % /
        0.64 px, with position given 0.5 points below free viewing),
        against 98.49 % / 0.75 px without the stage. A network keeps the
        width it was first trained with (``surround_sigma_``).
    schedule : AmnesicSchedule or None
        Plasticity schedule (None: t1=20, t2=200, c=2, r=2000).
    random_state : int or None
        Seeds the initial weights.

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
        it_grid=(20, 20),
        alpha_v2=0.75,
        gamma_v2=0.75,
        alpha_pp=0.25,
        alpha_it=0.25,
        n_iterations=3,
        neighbourhood=(3, 3, 1),
        neighbourhood_samples=None,
        neighbourhood_layers="v2",
        init="uniform",
        exclude_unfired=True,
        center_windows=True,
        normalize_windows=True,
        pulvinar_winner="window",
        competition="mixed",
        recruit_below=RECRUIT_DEFAULT,
        idle_samples=None,
        premotor_recruit_below=PREMOTOR_RECRUIT_DEFAULT,
        type_gate=TYPE_GATE_DEFAULT,
        pp_feedback_gain=PP_FEEDBACK_DEFAULT,
        surround_sigma=SURROUND_DEFAULT,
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
        self.exclude_unfired = exclude_unfired
        self.center_windows = center_windows
        self.normalize_windows = normalize_windows
        self.pulvinar_winner = pulvinar_winner
        self.competition = competition
        self.recruit_below = recruit_below
        self.idle_samples = idle_samples
        self.premotor_recruit_below = premotor_recruit_below
        self.type_gate = type_gate
        self.pp_feedback_gain = pp_feedback_gain
        self.surround_sigma = surround_sigma
        self.schedule = schedule
        self.random_state = random_state

    # ------------------------------------------------------------------ sizes
    _params_before_saved = {"type_gate": 0.0, "pp_feedback_gain": 1.0}
    """The values of parameters added later, for files saved before them (see :func:`cortexdev.io.load`)."""

    @property
    def n_positions(self) -> int:
        """Positions per axis."""
        return self.input_size - self.object_size + 1

    def _check_params(self) -> None:
        def integer(name, low):
            value = getattr(self, name)
            if not is_int(value) or value < low:
                raise ValueError(f"{name} must be an integer >= {low}, got {value!r}")

        for name, low in (("n_types", 1), ("object_size", 1), ("v2_depth", 1), ("n_iterations", 1)):
            integer(name, low)
        integer("input_size", self.object_size)
        for name in (
            "alpha_v2", "gamma_v2", "alpha_pp", "alpha_it", "recruit_below", "premotor_recruit_below", "type_gate",
            "pp_feedback_gain",
        ):
            value = getattr(self, name)
            if not isinstance(value, numbers.Real) or not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be a number in [0, 1], got {value!r}")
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
        if self.schedule is not None and not isinstance(self.schedule, AmnesicSchedule):
            raise TypeError(f"schedule must be an AmnesicSchedule or None, got {type(self.schedule).__name__}")
        neighbourhood_offsets(self.neighbourhood)

    def _initialize(self) -> None:
        self._check_params()
        rng = np.random.default_rng(self.random_state)
        n_pos, s2 = self.n_positions, self.object_size**2
        n_pp, n_it = int(np.prod(self.pp_grid)), int(np.prod(self.it_grid))

        def layer(grid, n_inputs, n_top, alpha):
            return InPlaceLayer(
                grid=tuple(grid), n_inputs=n_inputs, n_top=n_top, alpha=alpha, k=1,
                schedule=self.schedule, init=self.init, random_state=int(rng.integers(2**63)),
            ).initialize()

        # InPlaceLayer's alpha weights top-down; Eq. 5.5's alpha weights L4 (bottom-up).
        self.v2_ = layer((n_pos, n_pos, self.v2_depth), s2, n_pp + n_it, 1.0 - self.alpha_v2)
        self.pp_ = layer(tuple(self.pp_grid) + (1,), self.v2_.n_neurons, n_pos * n_pos, 1.0 - self.alpha_pp)
        self.it_ = layer(tuple(self.it_grid) + (1,), self.v2_.n_neurons, self.n_types, 1.0 - self.alpha_it)
        self.pm_ = layer((n_pos, n_pos, 1), n_pp, 0, 0.0)
        self.tm_ = layer((self.n_types, 1, 1), n_it, 0, 0.0)
        pixels = self.input_size**2
        self.v2_crs_ = np.zeros((self.v2_.n_neurons, pixels))
        self.pp_crs_ = np.zeros((n_pp, pixels))
        self.it_crs_ = np.zeros((n_it, pixels))
        self.pp_class_counts_ = np.zeros((n_pp, n_pos * n_pos), dtype=np.int64)
        self.it_class_counts_ = np.zeros((n_it, self.n_types), dtype=np.int64)
        self.n_samples_seen_ = 0
        self.surround_sigma_ = float(self.surround_sigma)
        self.pp_feedback_gain_ = float(self.pp_feedback_gain)
        self.v2_last_fired_ = np.full(self.v2_.n_neurons, -1, dtype=np.int64)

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
        return np.ascontiguousarray(images)

    def _surround(self, images: np.ndarray) -> np.ndarray:
        """The centre-surround stage: each image minus its Gaussian blur (``surround_sigma_`` px), or the images as they are."""
        sigma = getattr(self, "surround_sigma_", 0.0)  # saved before the stage existed: none
        if sigma == 0.0:
            return images
        return images - gaussian(images, sigma=(0.0, sigma, sigma), mode="reflect", preserve_range=True)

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
        if not hasattr(self, "v2_"):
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
        hood_samples = (
            self.n_types * self.n_positions**2 if self.neighbourhood_samples is None else self.neighbourhood_samples
        )
        schedule = self.v2_._schedule_array()
        v2, pp, it, pm, tm = self.v2_, self.pp_, self.it_, self.pm_, self.tm_
        grid = lambda layer: np.asarray(layer.grid_shape, dtype=np.int64)  # noqa: E731
        kernels.train_kernel(
            self._surround(images), images, positions, types, self.n_samples_seen_, hood_samples, self.neighbourhood_layers == "all",
            self.object_size, bool(self.center_windows), bool(self.normalize_windows), _PULVINAR_WINNERS[self.pulvinar_winner],
            self.competition == "separate", float(self.alpha_v2), float(self.gamma_v2), float(self.alpha_pp), float(self.alpha_it),
            int(self.n_iterations), neighbourhood_offsets(self.neighbourhood), neighbourhood_offsets(None), schedule,
            v2.bottom_up_, v2.top_down_, v2.ages_, grid(v2),
            pp.bottom_up_, pp.top_down_, pp.ages_, grid(pp),
            it.bottom_up_, it.top_down_, it.ages_, grid(it),
            pm.bottom_up_, np.zeros((pm.n_neurons, 0)), pm.ages_,
            tm.bottom_up_, np.zeros((tm.n_neurons, 0)), tm.ages_,
            self.v2_crs_, self.pp_crs_, self.it_crs_, self.pp_class_counts_, self.it_class_counts_,
            float(self.recruit_below), hood_samples if self.idle_samples is None else int(self.idle_samples),
            self.v2_last_fired_, float(self.premotor_recruit_below), float(self.type_gate), self._pp_gain(),
        )
        self.n_samples_seen_ += len(images)
        return self

    def fit(self, images, positions, types, epochs: int = 1) -> "WhereWhatNetwork":
        """Forget everything, then :meth:`partial_fit` ``epochs`` times over the stimuli."""
        self._check_params()
        images = self._check_images(images)
        positions = self._check_positions(positions, len(images))
        types = self._check_types(types, len(images))
        for name in [k for k in vars(self) if k.endswith("_") and not k.startswith("_")]:
            delattr(self, name)
        for _ in range(epochs):
            self.partial_fit(images, positions, types)
        return self

    # ------------------------------------------------------------ prediction
    def v2_bottom_up(self, images, chunk: int = _CHUNK) -> np.ndarray:
        """V2-L4 pre-responses (Eq. 5.2) of a batch of raw images, (N, n_v2), as matrix products.

        The images pass the centre-surround stage (``surround_sigma_``) first.

        For a row r of positions, the windows of every column c lie in image
        rows r .. r + s - 1, which are contiguous: with each neuron's weights
        zero-padded to the full image width, all neurons of the row are one
        matrix product ``image_rows @ W_row`` for the whole batch. The products
        run in float32 (twice the speed; cosines within about 1e-6 of the
        float64 ones that training uses), the norms and means in float64.
        The batch is processed ``chunk`` images at a time, so the temporaries
        stay small whatever its size (``chunk`` changes the result only by
        float32 rounding, about 1e-7).
        """
        if not hasattr(self, "v2_"):
            raise ValueError("this WhereWhatNetwork is not trained yet: call partial_fit first")
        images = self._check_images(images)
        if not is_int(chunk) or chunk < 1:
            raise ValueError(f"chunk must be a positive integer, got {chunk!r}")
        out = np.empty((len(images), self.v2_.n_neurons))
        for start, block in self._bottom_up_blocks(images, chunk):
            out[start : start + len(block)] = block
        return out

    def _bottom_up_blocks(self, images: np.ndarray, chunk: int):
        """Yield (start, V2-L4 pre-responses of images[start : start + chunk]) for checked images; one buffer, reused."""
        side, s, n_pos, depth = self.input_size, self.object_size, self.n_positions, self.v2_depth
        W = self.v2_.bottom_up_.reshape(n_pos, n_pos, depth, s, s)
        W_pad = np.zeros((n_pos, s, side, n_pos, depth), dtype=np.float32)
        for c in range(n_pos):
            W_pad[:, :, c : c + s, c, :] = W[:, c].transpose(0, 2, 3, 1)
        W_pad = W_pad.reshape(n_pos, s * side, n_pos * depth)
        w_norm = np.linalg.norm(W, axis=(3, 4)).reshape(n_pos, n_pos * depth)
        w_sum = W.sum(axis=(3, 4)).reshape(n_pos, n_pos * depth)
        size = min(chunk, len(images))
        mean, x_norm = np.empty((size, n_pos, n_pos)), np.empty((size, n_pos, n_pos))
        buffer = np.empty((size, n_pos, n_pos * depth))
        for start in range(0, len(images), chunk):
            block = self._surround(images[start : start + chunk])
            n = len(block)
            flat = block.reshape(n, side * side).astype(np.float32)
            # Window means and centred norms, from one integral image per image.
            kernels.window_stats(block, s, bool(self.center_windows), mean[:n], x_norm[:n])
            out = buffer[:n]
            for r in range(n_pos):
                dots = flat[:, r * side : (r + s) * side] @ W_pad[r]  # (n, n_pos * depth)
                m = np.repeat(mean[:n, r], depth, axis=1)
                denom = np.repeat(x_norm[:n, r], depth, axis=1) * w_norm[r]
                np.divide(dots - m * w_sum[r], denom, out=out[:, r], where=denom > 0)
                out[:, r][denom <= 0] = 0.0
            yield start, out.reshape(n, -1)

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
        if not hasattr(self, "v2_"):
            raise ValueError("this WhereWhatNetwork is not trained yet: call partial_fit first")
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
        v2, pp, it, pm, tm = self.v2_, self.pp_, self.it_, self.pm_, self.tm_
        candidates = [self._candidates(layer) for layer in (v2, pp, it, pm, tm)]
        for start, block in self._bottom_up_blocks(images, _CHUNK):
            part = slice(start, start + len(block))
            kernels.predict_kernel(
                block, given_p[part], given_t[part], self.competition == "separate",
                float(self.alpha_v2), float(self.alpha_pp), float(self.alpha_it), int(self.n_iterations), self._pp_gain(),
                v2.bottom_up_, v2.top_down_, candidates[0],
                pp.bottom_up_, pp.top_down_, candidates[1],
                it.bottom_up_, it.top_down_, candidates[2],
                pm.bottom_up_, candidates[3], tm.bottom_up_, candidates[4],
                out_p[part], out_t[part], out_v2[part],
            )
        return WhereWhatPrediction(np.column_stack(np.divmod(out_p, self.n_positions)), out_t, out_v2)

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
