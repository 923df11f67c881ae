"""Parameter sweeps of the paper's GA: ``missionplan sweep`` (the paper's Table 2, or a sweep TOML).

Modules (import the one you need; this package imports nothing at import time, so the command
line can register the subcommand cheaply):

* :mod:`~missionplan.sweep.design`: designs (``TABLE2``, ``SweepDesign.from_toml``) and their settings;
* :mod:`~missionplan.sweep.runs`: one run (``run_task``), run keys, generations to plateau;
* :mod:`~missionplan.sweep.executors`: this process, a local process pool, a Dask cluster;
* :mod:`~missionplan.sweep.results`: the results folder, fingerprints, summaries;
* :mod:`~missionplan.sweep.figures`, :mod:`~missionplan.sweep.page`: the PNGs and the HTML page;
* :mod:`~missionplan.sweep.core`: a whole sweep step by step (``open_sweep``, ``build_problem``,
  ``execute``, ``finish``); :mod:`~missionplan.sweep.command`: the subcommand.
"""

__all__: list[str] = []
