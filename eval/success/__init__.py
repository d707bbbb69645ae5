"""Animation success over a dataset (paper, Section 5 and Table 2), along its jobs:

- :mod:`eval.success.pool`: where predictions come from and what each worker process holds;
- :mod:`eval.success.judging`: detections matched to figures, each figure segmented three ways and posed, every
  stage judged by :mod:`eval.criteria`;
- :mod:`eval.success.summary`: rates, reasons, per-attribute rates, ``success.json`` and ``report.md``;
- :mod:`eval.success.run`: one run (:func:`~eval.success.run.evaluate_run`) and its folder
  (:func:`~eval.success.run.load_records`);
- :mod:`eval.success.sweep`: every run of a sweep (:func:`~eval.success.sweep.evaluate_sweep`);
- :mod:`eval.success.names`: the source and choice names they share.
"""
