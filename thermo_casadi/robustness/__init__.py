"""Robustness: one controller over a batch of chips (Monte Carlo), in process or on Dask.

``batch`` simulates many chips at once with the loop's law, sequencer and
board quantisation; ``spread`` samples the chips; ``execute`` runs the batch
in chunks (single process or ``dask.distributed``); ``report`` writes the
output folder of ``thermo-casadi robustness``.
"""
