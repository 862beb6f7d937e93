"""Evaluation of the whole pipeline on sorting and kitting scenes (thesis chapter 4)."""
