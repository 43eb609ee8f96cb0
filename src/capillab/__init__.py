"""capillab: capillary-force experiments, run files and liquid-bridge models.

The layers live in top-level folders and install as ``capillab.<layer>``
(drivers, simulators, analysis, daq, protocols).
"""

__version__ = "0.1.0"
