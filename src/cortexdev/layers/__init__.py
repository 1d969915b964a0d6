"""The in-place neuron layer, the one mechanism every network here is wired from (§4.6, Alg. 1, §5.6-5.7).

=====================  ===========================================================
part                   what it is
=====================  ===========================================================
``kernels``            the compiled arithmetic: pre-response (Eq. 4.10, 5.2-5.3),
                       top-k competition with grid neighbourhoods (Eq. 4.6, 5.4),
                       recruitment, the amnesic Hebbian update (Eq. 4.11, 5.7) and
                       norm upkeep, on one :class:`~cortexdev.layers.kernels.Area`
``growth``             a supervised layer's recruitment by error and fair share
                       (with merging once full) and its population read-out
``InPlaceLayer``       a layer's state (``bottom_up_``, ``top_down_``, ``ages_``,
                       grid) and its batched API on those kernels
=====================  ===========================================================

The pathway's layers, V1 filter development and the Where-What Network's
five areas are InPlaceLayers; their networks wire the kernels, and hold no
copy of the arithmetic.
"""

from cortexdev.layers import growth, kernels
from cortexdev.layers.layer import InPlaceLayer, gaussian_template, neighbourhood_offsets

__all__ = ["InPlaceLayer", "gaussian_template", "growth", "kernels", "neighbourhood_offsets"]
