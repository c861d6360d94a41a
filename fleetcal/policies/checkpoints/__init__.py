"""Shipped RL policy checkpoints (package data)."""
