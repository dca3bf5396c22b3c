"""Objects to put at the device's focus F. :mod:`scenes.pcb` is the synthetic PCB."""
