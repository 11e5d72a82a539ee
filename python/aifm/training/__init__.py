"""Training: hyperparameter files, the SB3 trainer and RLlib."""
