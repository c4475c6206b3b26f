"""PCR programs: the YAML format, the sequencer, running a program, its metrics and report.

:mod:`.program` reads and checks a program, :mod:`.sequencer` turns it into
set points per sample, :mod:`.runner` runs it on a board and writes the run
folder, :mod:`.metrics` / :mod:`.report` compute and draw what a run did,
:mod:`.evaluate` compares a run with the time-optimal limit on a model-backed board.
"""
