"""cosim: the fixed-step co-simulation master, scenarios, runners and the CLI.

``cosim`` may import ``lbkan_fmu`` and ``plants``; never the reverse.
"""
