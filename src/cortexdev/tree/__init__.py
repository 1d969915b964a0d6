"""IHDR and LBIHDR incremental trees (§2.4): the cognitive mapping engine.

========================  ========================================================
module                    concept
========================  ========================================================
``statistics``            x/y-clusters of a node, MDF subspace, the size-dependent
                          distance (SDNLL), Eq. 2.2-2.3
``balance``               local balance of a leaf, Eq. 2.5-2.7, k-means
``node``                  a node: prototypes of a leaf, balance job state
``tree``                  update-tree, spawning, k-best retrieval (§2.4.3)
``pixels``                prototypes of 8-bit pixels: their nearest ones exactly
                          from the bytes, bounded by block sums (the same sets
                          as retrieval's)
``estimators``            scikit-learn classifiers and regressors
========================  ========================================================
"""

from cortexdev.tree.estimators import IHDRClassifier, IHDRRegressor, LBIHDRClassifier, LBIHDRRegressor
from cortexdev.tree.statistics import NodeStatistics
from cortexdev.tree.tree import HDRTree

__all__ = ["IHDRClassifier", "IHDRRegressor", "LBIHDRClassifier", "LBIHDRRegressor", "HDRTree", "NodeStatistics"]
