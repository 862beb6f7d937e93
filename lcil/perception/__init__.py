"""Perception: the object table F from the top-down camera image (no simulator)."""
