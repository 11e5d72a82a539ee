"""Pictures: the software renderer of the env's frames and the matplotlib plots."""
