"""cortexdev: cortex-inspired developmental learning, one sample at a time.

=================  ===========================================================================
module             concept
=================  ===========================================================================
``plasticity``     amnesic average mu(n), learning rate Phi(n), amnesic mean and covariance
``decomposition``  Hebb, Oja and CCIPCA (§3.3)
``layers``         the in-place neuron layer and its compiled kernels (§4.6, Alg. 1, §5.6-5.7)
``pathway``        the sensorimotor pathway (chapter 4): attention, scenes, V1, sparse coding
``wwn``            the Where-What Network (chapter 5)
``tree``           IHDR and LBIHDR incremental trees (§2.4)
``motivation``     Q-learning of internal actions, Boltzmann exploration, the PUQ (§2.5)
``navigation``     the navigation agent on Gymnasium's CarRacing (chapter 2)
``data``           offline data: photographs, objects, Where-What stimuli, Fashion-MNIST
``io``             save and load without pickle (safetensors and JSON metadata, checksummed)
``viz``            figures: weight grids and curves
``experiments``    the jobs that regenerate the dissertation's tables and figures
``cli``            the ``cortexdev`` command, one subcommand per experiment
``_checks``        the parameter and input checks every learner shares
=================  ===========================================================================

The README maps each to the dissertation's sections; ``docs/`` holds the
benchmarks, the design notes and the changelog.
"""

__version__ = "0.1.0"
