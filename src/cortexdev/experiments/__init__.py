"""Experiments that regenerate the dissertation's tables and figures.

Each experiment is two modules: ``<name>`` holds a ``Config`` dataclass (one
documented field per knob) and ``run(config, progress=None) -> Result``,
which seeds everything up front and then loops; ``<name>_report`` holds
``write(result, out_dir)`` (``metrics.json``, figures, ``report.md``),
``report(metrics)`` (the Markdown) and ``summary(result)`` (the table the
command line prints).

========================  ========================================================
module                    concept
========================  ========================================================
``filters``               V1 filter development (§4.5.1, Fig. 4.5)
``pathway``               the in-place sensorimotor pathway (chapter 4, Table 4.3)
``trees``                 IHDR and LBIHDR update and retrieval times (§2.7.1)
``navigation``            Table 2.1 and the closed loop on CarRacing (chapter 2)
``wwn``                   the Where-What Network (§5.8) and its literal variants
``wwn_baseline``          the two-head CNN peer of the Where-What Network
``suite``                 online benchmark suite on real image streams: prequential
                          pass, held-out test, class-incremental tasks, peers
``streams``               the suite's data streams and its learners' one protocol
``protocol``              folds, the fold evaluation, per-sample timing
``summary``               the progress callback and the summary table every run
                          hands the command line
========================  ========================================================
"""
