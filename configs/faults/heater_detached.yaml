# The heater wire comes off 10 s into the run: the board keeps reporting the DAC value,
# but no power reaches the chip (a "cannot control" case for the control loop).
heater_detached_at_s: 10.0
