"""pursuit-env: multi-quadrotor pursuit-evasion with no-fly zones."""
