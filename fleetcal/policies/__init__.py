"""Calibrators behind one interface: LM, elasto-geometric LM, iterative Jacobian, EKF and the
learned policy (rsl-rl PPO adapter, training, shipped checkpoint).

May import cells only.
"""
