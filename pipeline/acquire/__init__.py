"""Acquisition: NI-DAQmx hardware (``daqmx``) and the virtual stand (``virtual``), both recorded
through one path (``recorder``) that journals every chunk (``journal``) before the next read."""
