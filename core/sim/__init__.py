"""The simulation of one trial (docs/design.md §5-§6): the scene compiled once per object and gripper, the
trial's schedule, the ONE stepping function (trial.py) and its state, the protocols as objects that judge a
trial (protocols.py: `paper`, `default`), the outcome rules (rules.py), the score, the pushes, the discovery
re-validation, the per-tick timeline viewers play, and the verdict in words (explain.py).

Above `grippers`, `geometry`, `formats` and the vocabulary; protocols are known here and above, never below.
"""
