"""Vision-based navigation (chapter 2) on Gymnasium's CarRacing.

========================  ==========================================================
module                    concept
========================  ==========================================================
``road``                  the 160×80 view, six attention windows, ground truth from
                          the track geometry (edge crossings, boundary types a1..a5,
                          teacher heading, desired path), a colour edge detector
``env``                   :class:`RoadEnv`, CarRacing observed through the view
``collect``               the teacher driver with exploration noise; recorded tracks
``convergence``           Figs. 2.9-2.11: visits until Q-learning converges, top-1
                          and top-k updating
``agent``                 :class:`NavigationAgent`: six window trees with the
                          motivational system (covert), a seventh tree for the
                          heading (overt), the teacher imposing wrong headings
``baselines``             the peers of Table 2.1: ridge regression and an
                          ALVINN-style CNN on the same inputs
========================  ==========================================================

``road``, ``env`` and ``collect`` need the ``driving`` extra (``gymnasium[box2d]``);
they are imported on use, not here.
"""
