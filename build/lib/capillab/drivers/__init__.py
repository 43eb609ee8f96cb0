"""Instrument drivers: bytes over a Transport, SI units at the boundary, typed errors.

May import transports (pyserial, pyvisa) and numpy; never analysis, simulators, daq or
protocols.
"""
