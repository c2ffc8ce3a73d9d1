"""GPD-style grasp candidate sampling on the object mesh (docs/design.md §7): surface samples and the reference
cloud, local frames, hand poses, outer and inner grasps, the grasp-quality rules and near-duplicate removal.

Above `sim` (the pair friction rule of the contact model) and `grippers` (the finger geometry); it runs no
trial.
"""
