"""Parameter sweeps over scenarios: many cases, in parallel, written incrementally to Parquet.

* :mod:`scenarios.sweep.spec`: the sweep file (base scenario, controllers, axes) and
  its expansion into deterministic cases, validated before anything runs;
* :mod:`scenarios.sweep.worker`: one case x controller -> one flat result row;
* :mod:`scenarios.sweep.engine`: running the rows on local processes or a Dask cluster;
* :mod:`scenarios.sweep.store`: the Parquet part files, compaction and the reader;
* :mod:`scenarios.sweep.plot`: heatmaps and curves of any metric;
* :mod:`scenarios.sweep.cli`: the ``l1wbc sweep`` and ``l1wbc sweep-plot`` subcommands.
"""
