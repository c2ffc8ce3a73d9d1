"""Evaluating runs against each other and against ground truth (docs/design.md §10): sources (run folders and
foreign grasp files), outcomes and time per grasp, coverage and precision by grasp similarity, centering,
label agreement with another dataset, Markdown reports and matplotlib plots.

Above `interop` and `run`: it reads run folders and other systems' grasp files; it never runs a trial.
"""
