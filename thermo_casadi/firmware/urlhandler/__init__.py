"""pyserial URL handler of the firmware package: ``fw://`` (see :mod:`.protocol_fw`).

:func:`thermo_casadi.board.urlhandler.register` lists this package by name in
``serial.protocol_handler_packages`` (no import: the board layer does not
depend on this one); pyserial imports ``protocol_fw`` when a ``fw://`` URL is opened.
"""
