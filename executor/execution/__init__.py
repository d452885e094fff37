"""Execution: carrying out a learned goal in a scene, stage by stage, and what it reports.

The stages, one module each, in the order `pipeline.execute_task` runs them: `perceive`,
`select`, `order`, `place` (with `arrange`), `grasp` (grasp and arm), `plan` (the motion),
`simulate`, `verify`; the strategies a failed stage may call: `relay`, `make_room` (its
spots from `aside`). They share one `state.Execution` and its `params.ExecutionParams`.
Beside them: the reports (`results`, `verdicts`), the room a region has (`room`), the
tracks that follow objects between perceptions (`tracks`), the replay (`replay`).

On motion (`executor.motion`) and the world, beside teaching: it imports neither teaching
nor the experiments (`tests/test_layering.py`).
"""
