"""Other systems' grasp files: reading ACRONYM, GraspGen, isaac_grasp, MultiGripperGrasp files (and our own)
as candidates or grasps, and exporting a run in their formats, each in the format's own frame and meaning.

Above `grippers` (a dataset's gripper frame comes from the gripper's calibration); it imports the
vocabulary, config, `formats` (file plumbing) and `grippers`, never `sim` or `run`.
"""
