"""The workload `make bench` times (`executor.experiments.bench`): the default scenario's
world, one planning scene, perceived seeded layouts with their key poses and path queries,
the pick-and-place executions, and the first pick-and-place of each task's scenes, each
built on first use and shared by the sections."""

import dataclasses
import functools
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

# The task of the pick-and-place runs and the seed its goal is taught with (T1's
# demonstrations are recorded once and cached, see executor.teaching.recording).
PICK_TASK = "T1"
TEACH_SEED = 0
# The tasks of the planning section.
PLANNING_TASKS = ("T1", "T2", "T3", "T4", "T5")


def timed(fn: Callable[[], Any]) -> tuple[Any, float]:
    """`fn()`'s value and its wall time (s)."""
    t0 = time.perf_counter()
    value = fn()
    return value, time.perf_counter() - t0


@dataclasses.dataclass(frozen=True, eq=False)
class Query:
    """A joint-space path query of one arm among the real scene's obstacles.

    Attributes:
        name: "approach" (home -> pre-grasp) or "transit" (lift -> pre-place, holding).
        arm: the arm.
        shelf: the perceived shelf pose.
        state: the collision scene (perceived objects, held object).
        q_base: the robot's 18 positions: where the other arm stays.
        start, goal: the arm's 9 rows (7 joints, 2 fingers) at the ends.
    """

    name: str
    arm: str
    shelf: Any
    state: Any
    q_base: np.ndarray
    start: np.ndarray
    goal: np.ndarray


class Bench:
    """What the sections share, built on first use: the default scenario, its world at the
    execution time step, one planning scene, perceived seeded layouts, their key poses and
    path queries, and the pick-and-place executions.

    Args:
        repeats: timed runs per figure.
        layouts: seeded layouts of the perception, ik and path sections.
        queries: path queries of the planner comparison (the first ones of the layouts).
        seed: the first layout's seed.
        kto: the trajectory optimisation's parameters (default `KtoParams()`).
    """

    def __init__(self, *, repeats: int = 5, layouts: int = 3, queries: int = 8, seed: int = 0,
                 kto: Any = None) -> None:
        if repeats < 1:
            raise ValueError(f"repeats={repeats!r} must be >= 1")
        if layouts < 1 or queries < 1:
            raise ValueError(f"layouts={layouts!r} and queries={queries!r} must be >= 1")
        self.repeats = repeats
        self.layouts = layouts
        self.queries = queries
        self.seed = seed
        self.kto = kto
        # IK times per kind of key pose, filled by `key_poses`.
        self.ik_times: dict[str, list[float]] = {}
        self.ik_outcomes: list[bool] = []

    @functools.cached_property
    def scenario(self):
        from executor.world.scenario import load_scenario

        return load_scenario()

    @functools.cached_property
    def world(self):
        from executor.experiments.evaluation import DEFAULT_TIME_STEP
        from executor.world.diagram import build_world

        return build_world(self.scenario, time_step=DEFAULT_TIME_STEP)

    @functools.cached_property
    def params(self):
        from executor.execution.params import ExecutionParams

        return ExecutionParams()

    @functools.cached_property
    def scene(self):
        from executor.motion.scene import PlanningScene

        return PlanningScene(self.scenario, params=self.params.motion, seed=self.seed)

    @functools.cached_property
    def scenes(self) -> list[dict[str, Any]]:
        """Per seeded layout: its context, perceiver, frame and perceived state."""
        from executor.world.layout import sample_layout
        from executor.world.camera import make_perceiver

        out = []
        for k in range(self.layouts):
            context = self.world.create_context()
            layout = sample_layout(self.scenario, np.random.default_rng(self.seed + k))
            self.world.apply_layout(context, layout)
            perceiver = make_perceiver(self.world)
            rgb, depth = self.world.render(context)
            state = perceiver.perceive(rgb, depth)
            out.append({"layout": layout, "context": context, "perceiver": perceiver, "frame": (rgb, depth),
                        "state": state})
        return out

    @functools.cached_property
    def path_queries(self) -> list[Query]:
        """The approach and transit queries of every perceived object's key poses (each
        key pose solved `repeats` times for the ik section's times)."""
        return [q for scene in self.scenes for q in self._key_poses(scene)]

    def _solve(self, kind: str, *args: Any, **kwargs: Any):
        result = None
        for _ in range(self.repeats):
            result, seconds = timed(lambda: self.scene.solve_ik(*args, **kwargs))
            self.ik_times.setdefault(kind, []).append(seconds)
        self.ik_outcomes.append(result.success)
        return result

    def _key_poses(self, scene: dict[str, Any]) -> list[Query]:
        """As the executor builds them (executor.execution.grasp `grasp_option`, `place_solution`):
        the first grasp of each object with the nearer arm; pre-place above the shelf for
        objects on the table, above the table in front of the arm for those on the shelf."""
        from pydrake.math import RigidTransform

        from executor.motion.grasping import GraspError, estimate_object, grasp_candidates, place_pose
        from executor.motion.collision import SceneState
        from executor.world.tasks import ShelfPose

        state = scene["state"]
        pose = state.landmarks.get("shelf")
        if pose is None:
            return []
        shelf = ShelfPose(*pose)
        gp = self.params.grasp
        sc = self.scene
        estimates = [estimate_object(b, self.scenario, tuple(pose), params=gp) for b in state.beliefs]
        queries = []
        for estimate in estimates:
            others = tuple(o.obstacle() for o in estimates if o is not estimate)
            try:
                grasp = grasp_candidates(estimate, gp)[0]
            except GraspError:
                continue
            arm = min(self.world.arms, key=lambda a: float(np.hypot(*(np.asarray(estimate.p_W) - sc.shoulder(a)[:2]))))
            rows = sc.arm_rows(arm)
            with_target = SceneState(others + (estimate.obstacle(),))
            held = SceneState(others, grasp.held(shrink=self.params.held_shrink))
            pre = self._solve("pregrasp", arm, grasp.pregrasp(gp), shelf=shelf, q_seed=sc.home,
                              opening=grasp.opening, state=with_target)
            if not pre.success:
                continue
            at = self._solve("grasp", arm, grasp.X_WG, shelf=shelf, q_seed=pre.q, opening=grasp.opening,
                             state=SceneState(others), restarts=0)
            if not at.success:
                continue
            lift = self._solve("lift", arm, grasp.lifted(gp), shelf=shelf, q_seed=at.q, opening=grasp.across,
                               state=held, restarts=0)
            if not lift.success:
                continue
            queries.append(Query("approach", arm, shelf, with_target, sc.home.copy(),
                                 _arm_at(sc.home, rows, grasp.opening), _arm_at(pre.q, rows, grasp.opening)))
            table = self.scenario.table
            if estimate.support == "table":
                target, z = (shelf.x, shelf.y), table.top_z + self.scenario.shelf.height
            else:
                target, z = (0.3, 0.8 * float(sc.shoulder(arm)[1])), table.top_z
            X_place = place_pose(grasp, target, z, 0.0, gp)
            X_pre = RigidTransform(X_place.rotation(), X_place.translation() + [0.0, 0.0, gp.approach_height])
            preplace = self._solve("preplace", arm, X_pre, shelf=shelf, q_seed=lift.q, opening=grasp.across,
                                   state=held, restarts=1, repair=False)
            if not preplace.success:
                continue
            queries.append(Query("transit", arm, shelf, held, lift.q.copy(), _arm_at(lift.q, rows, grasp.across),
                                 _arm_at(preplace.q, rows, grasp.across)))
        return queries

    def validity(self, query: Query) -> Callable[[np.ndarray], bool]:
        """Validity of the query's arm's 7 joints in its scene (fingers as at the start)."""
        self.scene.set_shelf(query.shelf)
        self.scene.set_state(query.state, query.arm)
        valid = self.scene.arm_validity(query.arm, query.q_base)
        fingers = query.start[7:]
        return lambda q7: valid(np.concatenate([q7, fingers]))

    def plan(self, query: Query) -> np.ndarray:
        """The product's path for a query (9 rows per waypoint)."""
        from executor.motion.planning import plan_path

        rows = self.scene.arm_rows(query.arm)
        path7 = plan_path(query.start[:7], query.goal[:7], self.validity(query), self.scene.lower[rows[:7]],
                          self.scene.upper[rows[:7]], seed=self.seed, params=self.params.motion.planner)
        return np.column_stack([path7, np.tile(query.start[7:], (len(path7), 1))])

    @functools.cached_property
    def paths(self) -> list[tuple[Query, np.ndarray]]:
        """Each query's path, planned once (for the timing section)."""
        from executor.motion.planning import PlanningError

        out = []
        for query in self.path_queries:
            try:
                out.append((query, self.plan(query)))
            except PlanningError:
                pass
        return out

    @functools.cached_property
    def executions(self) -> list[Any]:
        """`repeats` executions of T1 with its taught goal, each on a seeded layout with one
        marker (and every object that T1 leaves alone): one pick-and-place each."""
        from executor.execution.pipeline import execute_task
        from executor.world.layout import sample_layout
        from executor.world.tasks import qualifies
        from executor.teaching.teaching import teach_task

        print(f"bench: teaching {PICK_TASK} (its demonstrations are recorded once, then cached) ...",
              file=sys.stderr, flush=True)
        goal = teach_task(PICK_TASK, scenario=self.scenario, seed=TEACH_SEED).goal
        spec = self.scenario.task(PICK_TASK)
        work = [o.name for o in self.scenario.objects if qualifies(o, spec)]
        rest = [o.name for o in self.scenario.objects if not qualifies(o, spec)]
        reports = []
        for k in range(self.repeats):
            seed = self.seed + k
            objects = [work[k % len(work)], *rest]
            context = self.world.create_context()
            layout = sample_layout(self.scenario, np.random.default_rng(seed), task=PICK_TASK, satisfied_share=0.0,
                                   objects=objects)
            self.world.apply_layout(context, layout)
            reports.append(execute_task(self.world, context, goal, PICK_TASK, seed=seed, params=self.params,
                                        scene=self.scene))
        return reports

    def first_plans(self, task: str) -> list[float | None]:
        """The planning time of the first pick-and-place of `repeats` scenes of `task` (None
        where it failed), each as `grounded evaluate` draws and perceives it, with the goal
        that `grounded evaluate` teaches by default."""
        from executor.execution.order import nearest_first
        from executor.execution.params import ExecutionFailure
        from executor.execution.perceive import perceive
        from executor.execution.plan import plan_pick_place
        from executor.execution.select import select_work
        from executor.execution.simulate import settle
        from executor.execution.state import open_execution
        from executor.execution.tracks import track_of
        from executor.experiments.evaluation import scene_layout
        from executor.teaching.teaching import source_library, teach_task

        print(f"bench: teaching {task} ...", file=sys.stderr, flush=True)
        # Teaching grounds the task's concepts into its library: a fresh one for each task.
        library = source_library(self.scenario, task, seed=TEACH_SEED)
        goal = teach_task(task, scenario=self.scenario, seed=TEACH_SEED, library=library).goal
        seconds: list[float | None] = []
        for seed in range(self.seed, self.seed + self.repeats):
            context = self.world.create_context()
            self.world.apply_layout(context, scene_layout(self.scenario, task, seed)[0])
            self.scene.seed = seed
            run = open_execution(self.world, context, goal, task, seed=seed, params=self.params, scene=self.scene,
                                 replay=None)
            settle(run)
            state = perceive(run)
            work, _ = select_work(goal, [track_of(b, None) for b in state.beliefs])
            work = nearest_first(work, run.shoulders)
            if not work:
                continue
            run.pending = tuple(work[1:])
            t0 = time.perf_counter()
            try:
                plan_pick_place(run, work[0], state)
                seconds.append(time.perf_counter() - t0)
            except ExecutionFailure:
                seconds.append(None)
        return seconds


def _arm_at(q: np.ndarray, rows: np.ndarray, opening: float) -> np.ndarray:
    """An arm's 9 rows of the robot's positions `q`, its fingers at `opening` (m, both)."""
    out = q[rows].copy()
    out[7:] = 0.5 * opening
    return out
