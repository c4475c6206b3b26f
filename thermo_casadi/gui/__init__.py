"""The live GUI: a Tk window over a control loop running in a worker thread."""
