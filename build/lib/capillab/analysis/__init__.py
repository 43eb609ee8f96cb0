"""Pure functions: capillary models, fits, run-file reading and reanalysis.

May import numpy, scipy, h5py (and opencv for images); never drivers, simulators,
daq or protocols.
"""
