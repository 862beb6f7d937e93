"""The command language: tagging, grammar, parsing into sub-tasks, wordings, word vectors.

Pure Python and NLTK: nothing here imports MuJoCo.
"""
