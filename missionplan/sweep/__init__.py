"""Parameter sweeps of the paper's GA (see :mod:`missionplan.sweep.command`)."""
