"""Launchers and helpers for tests, benches and the demo: free loopback ports, the SITL as a subprocess, the
vehicle stack stepped in a plain loop. Never imported by the companion's flight code paths, only by its demo
command.
"""
