"""Drivers: the only place that talks to a robot or the simulator."""
