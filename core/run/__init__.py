"""Running trials at scale and what runs them: executors (one process, a worker pool, Ray), the run folder and
its files, a job (prepare, sample, validate, audit), batches and their manifests, robustness re-trials, the
label audit, the gripper check and MP4 recording.

Above `render`, `sampling` and `sim`: it calls the one stepping function (through `label_candidate` and
`run_request`) and never a second physics loop.
"""
