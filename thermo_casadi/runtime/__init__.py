"""The real-time layer: the deadline-driven loop, host safety, logs, and the controller factory.

:mod:`.loop` runs one board with one :class:`~thermo_casadi.interfaces.Controller`;
:mod:`.safety` holds the host interlocks; :mod:`.controllers` steps a compiled
PI-family law; :mod:`.prepare` turns a controller name, ``gains.json`` or
codegen folder into a loop-ready controller (it sits above every controller
kind, so it is the one place that knows them all).
"""
