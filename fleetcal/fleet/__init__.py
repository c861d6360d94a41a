"""The fleet coordinator and its robot-side agent.

Keys, codec, drift detector, scheduler, workspace overlap, config, SQLite store, the pure
coordinator core, the zenoh transport (the one zenoh import), the daemon, its HTTP status and
metrics, and the agent a robot runs. May import cells and policies only; nothing here knows
about scenario runs, reports or benchmarks.
"""
