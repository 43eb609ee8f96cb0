"""The application shell: bench config, run engine, recorder, CLI.

May import drivers and analysis; loads protocols by name.
"""
