"""fleetcal: simulator for fleets of self-calibrating industrial robot arms."""

__version__ = "0.1.0"
