"""The mission as a state machine: observations in, setpoints and events out; no I/O, threads or clocks.

:class:`companion.mission.tower.TowerMission` flies the electric-tower measurement (docs/architecture.md); its
inputs and outputs are the typed values of :mod:`companion.mission.types`.
"""
