"""cortexdev: cortex-inspired developmental learning, one sample at a time.

Modules (see the README for the systems of the dissertation they implement):
``plasticity`` (amnesic average), ``decomposition`` (Hebb, Oja, CCIPCA),
``layers`` (the in-place neuron layer), ``pathway`` (V1 filters and the
sensorimotor pathway), ``data``, ``io`` (save/load without pickle), ``viz``,
``experiments`` and ``cli``.
"""

__version__ = "0.1.0"
