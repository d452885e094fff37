"""What the stages of one execution share: the scene they act on, the goal, the
parameters, and the tallies they keep (plans run, issues seen, time spent); and what
happened to each selected object before it is verified.

`open_execution` builds it, in the order the execution always has (the camera's random
stream before the simulator), so that the same seed gives the same execution.
"""

import dataclasses
from typing import Any

import numpy as np
import numpy.typing as npt
from pydrake.systems.framework import Context

from executor.execution.params import ExecutionParams
from executor.execution.tracks import Track
from executor.motion.placement_rules import PlacementRules
from executor.motion.scene import PlanningScene
from executor.world.camera import Camera, make_perceiver
from executor.world.diagram import World
from learning.goal import TaskGoal

FloatArray = npt.NDArray[np.float64]

# The camera's faults draw from np.random.default_rng([seed, CAMERA_STREAM]).
CAMERA_STREAM = 1


@dataclasses.dataclass(eq=False)
class Execution:
    """One execution's state, passed from stage to stage (mutable: the tallies grow).

    Attributes:
        world, context: the simulated world and the root context it is simulated in.
        goal: the learned goal (hC, hE).
        task, task_spec: the task's name and its scenario entry (ground truth, grading only).
        seed: seeds every random choice.
        params: the execution's parameters.
        scene: the planning scene.
        rules: the geometry of putting objects down.
        replay: the replay recorder, or None.
        camera, perceiver: the scenario's camera and the perception on its frames.
        simulator: the simulator advancing `context`.
        q_home: the robot's home positions.
        shoulders: each arm's shoulder (x, y) in W.
        plan_counter: motions planned so far (each seeds its planner from it).
        runs: plans run so far (an object that failed is tried again after others moved).
        pending: the selected objects not attempted yet: a placement should leave them room.
        issues: what went wrong on the way without failing an object (lost frames, ...).
        goal_candidates: hE's placement candidates by perceived shelf pose (x, y, yaw), kept
            (`executor.execution.place.goal_candidates`).
        planning_s, simulated_s, simulation_wall_s: time spent planning (wall), simulated,
            and simulating (wall).
    """

    world: World
    context: Context
    goal: TaskGoal
    task: str
    task_spec: Any
    seed: int
    params: ExecutionParams
    scene: PlanningScene
    rules: PlacementRules
    replay: Any
    camera: Camera
    perceiver: Any
    simulator: Any
    q_home: FloatArray
    shoulders: dict[str, FloatArray]
    plan_counter: int = 0
    runs: int = 0
    pending: tuple[Track, ...] = ()
    issues: list[str] = dataclasses.field(default_factory=list)
    goal_candidates: dict[tuple[float, float, float], list[Any]] = dataclasses.field(default_factory=dict)
    planning_s: float = 0.0
    simulated_s: float = 0.0
    simulation_wall_s: float = 0.0

    @property
    def scenario(self) -> Any:
        return self.world.scenario


def open_execution(
    world: World,
    context: Context,
    goal: TaskGoal,
    task: str,
    *,
    seed: int,
    params: ExecutionParams,
    scene: PlanningScene,
    replay: Any,
) -> Execution:
    """The state of a new execution of `goal` in the scene of `context`: its camera and
    perception, the replay started, a simulator on `context`."""
    rules = PlacementRules(world.scenario, params.placement, params.grasp)
    task_spec = world.scenario.task(task)
    # The camera's injected faults draw from their own stream of the seed.
    camera = Camera(world, np.random.default_rng([seed, CAMERA_STREAM]))
    perceiver = make_perceiver(world)
    if replay is not None:
        replay.start()
    simulator = world.make_simulator(context)
    q_home = world.home_positions()
    shoulders = {arm: scene.shoulder(arm)[:2] for arm in world.arms}
    return Execution(world=world, context=context, goal=goal, task=task, task_spec=task_spec, seed=seed,
                     params=params, scene=scene, rules=rules, replay=replay, camera=camera, perceiver=perceiver,
                     simulator=simulator, q_home=q_home, shoulders=shoulders)


@dataclasses.dataclass
class Outcome:
    """What happened to one selected object before verification (internal)."""

    stage: str = "done"
    reason: str = ""
    attempts: int = 0
    relays: int = 0
    arm: str | None = None
    target: tuple[float, float, float] | None = None
    support: str | None = None
    planning_s: list[float] = dataclasses.field(default_factory=list)
    room: bool | None = None
    # How many plans had run when it failed: it is tried again once more have.
    failed_after: int = 0

    def fail(self, stage: str, reason: str) -> None:
        self.stage, self.reason = stage, reason
