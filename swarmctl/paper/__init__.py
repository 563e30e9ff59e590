"""Reproducing the paper: which runs make each figure, the claims checked on them, the
drawing, and the report (``swarmctl reproduce``)."""
