"""The fixed, seeded benchmark (`graspstudio bench`): label and timing figures of whole runs and of each stage
against the engine floor (`mujoco.rollout` replaying the same steps), written to bench/results.json,
BENCHMARKS.md and the README's numbers block.

Above `evaluation`: it runs jobs, trials and audits and may import every core layer below the CLI; speed and
memory targets are met here, never asserted in a test.
"""
