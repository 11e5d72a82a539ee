"""Evaluation of controllers on fixed seeds: episodes, controllers, the report."""
