"""Training and evaluation with Stable-Baselines3."""
