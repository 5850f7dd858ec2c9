"""Figures (matplotlib, drawn off-screen to PNG): convergence plots and deformed shapes."""
