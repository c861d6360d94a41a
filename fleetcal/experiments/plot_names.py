"""The files a run's plots are written to (plots.py draws them; this module imports no
matplotlib, so a command checks where they go before any work)."""

PLOT_FILES = ("convergence.png", "disturbances.png", "final_error.png")
