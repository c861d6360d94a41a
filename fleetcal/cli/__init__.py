"""The `fleetcal` command line: the parser (main.py) and one module per command.

Top layer: may import experiments, bench, fleet, policies and cells; nothing imports it.
"""
