"""Identification while a plant runs: the engine, the wrappers, novelty, SB3, model env."""
