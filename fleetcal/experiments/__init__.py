"""Experiments: scenario runs and what they produce.

Paired episodes, the scenario runner, summaries, reports, plots, provenance, the paired
evaluation of the learned calibrator, the regime suite (suite*.py: held-out paired seeds,
default and oracle-tuned classics, computed target ratios), and the fleet_factory scheduler
comparison (cells with lifelong drift run against the real coordinator). May import fleet,
policies and cells.
"""
