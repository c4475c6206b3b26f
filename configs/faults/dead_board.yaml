# The board stops answering 5 s into the run (its heater goes off with it).
stop_answering_at_s: 5.0
