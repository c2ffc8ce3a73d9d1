"""Offscreen rendering of trials (docs/design.md §12): the GL backend chosen before mujoco is imported, the
renderer, the overlay, MP4 writing, the gripper check's still and the viewer-neutral scene data (meshes,
poses, contacts, markers) the studio and the share page draw.

Above `sampling` and `sim`: it renders what a trial state holds and never steps a trial itself (the recorder
that replays trials is `core.run.recording`).
"""
