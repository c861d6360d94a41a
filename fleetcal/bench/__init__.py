"""Scaling benchmarks: core costs (FK, twin, estimators), cell throughput, fleet throughput.

Each prints a table and writes JSON and PNG stamped with commit and machine. May import
experiments, fleet, policies and cells.
"""
