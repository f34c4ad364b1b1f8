"""Learning: the privileged PPO teacher, the DAgger-distilled blind student, runs and checkpoints."""
