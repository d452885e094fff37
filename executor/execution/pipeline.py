"""Carrying out a learned goal: perceive, select, place, grasp, move, simulate, verify.

`execute_task(world, context, goal, task, seed=...)` runs the design card's
planning-integrated executor on the scene in `context`:

1. Select: perceive the scene; the beliefs that satisfy hC and do not yet satisfy hE are
   the work, nearest to a shoulder first.
2. Place: candidates at the prototype of hE's location models, then outward by decreasing
   activation (executor.motion.placement), rejecting footprints that collide, overhang their
   support or cannot be reached (IK with the grasp's hand-object pose).
3. Grasp from the belief (executor.motion.grasping); key poses by IK, either arm, chosen by
   reachability and then motion length.
4. Move: open, approach, descend, close, lift, transit, lower, open, retreat, return, each
   planned, timed and densely re-checked (executor.motion.scene).
5. Simulate with contact physics (friction grasp). The fingers' opening tells a dropped
   or missed object (they close past its width); the arm then backs off, the scene is
   perceived again and a new grasp is tried, up to `max_attempts`.
6. Verify after the objects settle: re-perceive, grade each object against the learned
   goal (margin r) and the task's true predicate (signed distance d), and list the other
   objects that moved more than `disturbed_distance`.

An object that finds no free spot in the goal's region, or no grasp its fingers get down
to, because of objects the goal does not select, has up to `make_room` of them moved out of
its way first: each one without which it would have that spot or grasp, put down outside
hE's region and away from the selected objects (`_Execution.make_room`), and reported under
`moved_aside`. After the first pass over the work, the objects that found no spot or grasp
are tried again while others have moved since.

The robot's decisions use perception only. The simulator's ground truth is read for
grading alone: the true verdicts, which objects were disturbed, and the names in the
report. Every object not done says the stage that failed and why.

The camera is the scenario's (`executor.world.camera.Camera`), with its injected
faults: a lost frame is captured again, up to `capture_attempts` times, before the
perception fails (the object's stage "perceive", or "verify" at the end).
"""

import dataclasses
import itertools
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import numpy.typing as npt
from pydrake.math import RigidTransform
from pydrake.systems.framework import Context
from scipy.optimize import linear_sum_assignment

from executor.execution.results import (
    STAGES,
    Disturbance,
    ExecutionReport,
    ExecutionTiming,
    MovedAside,
    ObjectResult,
    Skipped,
)
from executor.execution.room import Room, fit_in_turn, true_region_candidates
from executor.execution.verdicts import FAILED, SUCCESSES, VerdictThresholds, learned_verdict, true_verdict
from executor.motion.collision import Obstacle, SceneState
from executor.motion.goal_reach import check_goal_reachable
from executor.motion.grasping import (
    Grasp,
    GraspError,
    GraspParams,
    ObjectEstimate,
    estimate_object,
    grasp_candidates,
    place_pose,
)
from executor.motion.moves import Move, TimedMotion, first_contact, joint_distance, plan_motion, straight_line_via
from executor.motion.params import MotionParams
from executor.motion.placement import (
    Fitting,
    Placement,
    PlacementCandidate,
    choose_placement,
    leave_room_first,
    placement_candidates,
    satisfies_placement,
)
from executor.motion.planning import PlanningError, edge_is_free
from executor.motion.scene import PlanningScene
from executor.motion.timing import to_piecewise_polynomial
from executor.world.diagram import World
from executor.world.footprints import Footprint, Support, from_frame
from executor.world.layout import room_in_region
from executor.world.tasks import ShelfPose, in_task, marker_polygon, satisfies, target_signed_distance, true_region
from learning.goal import CRITERION, GoalEvaluation, GoalTerm, TaskGoal
from perception.state import Belief, WorldState

FloatArray = npt.NDArray[np.float64]

# The camera's faults draw from np.random.default_rng([seed, CAMERA_STREAM]).
CAMERA_STREAM = 1
# After the first pass over the work, the objects that found no spot or grasp are tried
# again, at most this many more times, each while other objects moved since they failed.
RETRY_PASSES = 2
# Relay spots lie within this distance (m) of the robot's mid-plane (y_W = 0), where both
# arms reach; objects moved out of the way go there last.
RELAY_BAND = 0.2

@dataclasses.dataclass(frozen=True)
class PlacementParams:
    """How placement targets are chosen.

    Attributes:
        samples_per_model: uniform samples drawn in each location model's PCA box.
        max_margin: only targets with hE margin r at most this are used, so that the object
            lands inside the learned region (perception and placement err by mm).
        preferred_margin: targets with r at most this are tried first (graded clearly).
        clearance: least gap (m) between the placed footprint and other objects' or fixtures'.
        hand_clearance: least gap (m) between the open fingers, as they let go beside the
            placed object, and other objects or fixtures (above the IK's minimum distance,
            so that a spot that passes is one IK can reach without touching).
        edge_margin: how far inside its support's edges the footprint stays (m).
        max_reach_checks: unreachable candidates tried before giving up.
        reach_checks_before_relay: the same when only one arm reaches the object and the
            other might take it from a relay spot.
        similar_reach: when one arm reaches a candidate, another is tried too only if its
            shoulder is at most this much farther from it (m); the shorter motion decides.
        relay_margin: a relay spot is chosen only when the onward placement fits with the
            object's footprint grown by this (m) on every side. 0 by default: the onward
            placement is planned afresh from where the relayed object is seen, and a grown
            footprint refused relays to a goal with just the room for the object (in 20
            scenes each, 4 of T4's 60 objects and 1 of T2's 18).
        relay_onward_checks: relay spots whose onward placement is checked before the
            search gives up.
        relay_grid: spacing (m) of the grid of relay spots over each support. At 1.5 cm a
            tea bag that only the left arm takes found no spot from which the right arm
            takes it on (T2, seed 12); at 1 cm it does.
        max_turns: how many yaws are tried at each candidate (see `turns`): the object as
            it lies, squared with its support's edges, alongside its neighbours, every 30°.
        room_checks: how many free candidates are checked for leaving room for the objects
            still to be placed (see `_Execution.leave_room`); 0 takes the first free one.
        room_margin: in that check, the object placed is taken as this much larger on every
            side (m): it lands, and is seen, a few millimetres off its target.
        arrange_objects: how many objects (the one being placed, then those still to do)
            are arranged together in the goal's region, each where an arm that can take it
            reaches (see `_Execution.arrange`); 1 places each on its own. Each one more
            multiplies the orders tried.
        arrange_reach_checks: in that arrangement, free spots whose reach is checked for
            each object before the order is given up.
        aside_margin: a bystander moved out of the way (`ExecutionParams.make_room`) is put
            down this far (m) beyond hE's region and beyond the selected objects' footprints
            (the fingers' room is about 2 cm).
        aside_candidates: bystanders checked, each time room is made, for whether moving
            them would help (a placement check, or grasp IK, each).
    """

    samples_per_model: int = 500
    max_margin: float = 0.97
    preferred_margin: float = 0.7
    clearance: float = 0.004
    hand_clearance: float = 0.007
    edge_margin: float = 0.01
    max_reach_checks: int = 25
    reach_checks_before_relay: int = 6
    similar_reach: float = 0.1
    relay_margin: float = 0.0
    relay_onward_checks: int = 3
    relay_grid: float = 0.01
    max_turns: int = 10
    room_checks: int = 40
    room_margin: float = 0.006
    arrange_objects: int = 2
    arrange_reach_checks: int = 5
    aside_margin: float = 0.03
    aside_candidates: int = 3


@dataclasses.dataclass(frozen=True)
class ExecutionParams:
    """Parameters of one execution.

    Attributes:
        max_attempts: grasp attempts per object (a slipped or dropped object is retried
            with a new grasp from a new perception).
        max_relays: how often an object may be set down on the way for the other arm,
            when no single arm reaches both it and the goal's region.
        thresholds: where the verdicts change.
        motion: planning and timing.
        grasp: grasp geometry.
        placement: placement sampling and checks.
        grasp_rounds: how many grasps per arm are tried when the motion of one cannot be
            planned (each round moves on to the next grasp of the arms that failed).
        settle_time: simulated seconds at most for the objects to come to rest, at the
            start and before verifying.
        disturbed_distance: another object that moved more than this (m) was disturbed.
        start_delay: seconds between planning and the start of a motion in simulation.
        held_shrink: how far (m) the held object's planning box is shrunk per face, so that
            it does not touch the support it leaves or lands on (above the checker's padding).
        capture_attempts: how many frames are captured, when the camera loses them, before
            a perception fails.
        make_room: how many bystanders (objects the goal does not select) may be moved out
            of the way of one selected object that finds no free spot in the goal's region,
            or no grasp, because of them (`_Execution.make_room`); 0 moves only what the
            goal selects. Each is reported (`ExecutionReport.moved_aside`).
    """

    max_attempts: int = 3
    max_relays: int = 1
    thresholds: VerdictThresholds = VerdictThresholds()
    motion: MotionParams = MotionParams()
    grasp: GraspParams = GraspParams()
    placement: PlacementParams = PlacementParams()
    grasp_rounds: int = 3
    settle_time: float = 1.5
    disturbed_distance: float = 0.01
    start_delay: float = 0.05
    held_shrink: float = 0.007
    capture_attempts: int = 3
    make_room: int = 2

    def __post_init__(self) -> None:
        if self.max_attempts < 1:
            raise ValueError(f"max_attempts={self.max_attempts!r} must be >= 1")
        if self.make_room < 0:
            raise ValueError(f"make_room={self.make_room!r} must be >= 0 (0: never move a bystander)")
        if self.capture_attempts < 1:
            raise ValueError(f"capture_attempts={self.capture_attempts!r} must be >= 1")
        if self.held_shrink <= self.motion.padding:
            raise ValueError(
                f"held_shrink={self.held_shrink!r} must exceed the checker's padding {self.motion.padding!r}, "
                "or the held object collides with the support it is lifted from"
            )


class ExecutionFailure(Exception):
    """One object's failure at a stage; caught per object and turned into its result."""

    def __init__(self, stage: str, reason: str) -> None:
        if stage not in STAGES:
            raise ValueError(f"unknown stage {stage!r}; stages: {', '.join(STAGES)}")
        self.stage = stage
        self.reason = reason
        super().__init__(f"{stage}: {reason}")


def stage_of(error: PlanningError) -> str:
    """The report's stage for a planning error's stage ("ik:pregrasp" -> "ik", ...)."""
    head = error.stage.split(":", 1)[0]
    return {"ik": "ik", "place": "place", "path": "path", "timing": "path", "check": "path"}.get(head, "path")


@dataclasses.dataclass(frozen=True, eq=False)
class PickPlacePlan:
    """A planned pick-and-place of one object.

    Attributes:
        arm: the arm.
        estimate: the object as perception saw it.
        grasp: the grasp.
        placement: the chosen placement.
        turn: the yaw (rad) the object is turned by.
        motion: the timed motion of the arm's 9 rows.
        q_start: the robot's positions at the start (18).
        relay: True when the placement is a relay spot on the way, not the goal.
    """

    arm: str
    estimate: ObjectEstimate
    grasp: Grasp
    placement: Placement
    turn: float
    motion: TimedMotion
    q_start: FloatArray
    relay: bool = False

    @property
    def target(self) -> tuple[float, float, float]:
        fp = self.placement.footprint
        return (fp.x, fp.y, self.placement.support.z)


@dataclasses.dataclass
class Track:
    """One perceived object followed through the execution (mutable).

    After a failed grasp the object may lie anywhere the hand carried it: `carried_xy`
    holds the start and end of that way until the object is seen again."""

    id: str
    appearance: FloatArray
    expected_xy: FloatArray
    belief: Belief | None
    truth: str | None
    moved: bool = False
    # The way the hand carried it: (k, 2) points in W, in order (k >= 2), or None.
    carried_xy: npt.ArrayLike | None = None

    def distance(self, p_xy: FloatArray) -> float:
        """How far `p_xy` lies from where the object is expected (or from the way it was carried)."""
        d = float(np.hypot(*(p_xy - self.expected_xy)))
        if self.carried_xy is not None:
            way = np.asarray(self.carried_xy, dtype=np.float64)
            a, ab = way[:-1], np.diff(way, axis=0)
            s = np.clip(np.einsum("ij,ij->i", p_xy - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-12), 0, 1)
            d = min(d, float(np.min(np.hypot(*(p_xy - a - s[:, None] * ab).T))))
        return d


@dataclasses.dataclass
class _PlaceSolution:
    """One arm's key configurations and straight lines at one placement (internal)."""

    q_place: FloatArray
    q_preplace: FloatArray
    q_retreat: FloatArray
    lower: tuple[FloatArray, ...]
    retreat: tuple[FloatArray, ...]


@dataclasses.dataclass
class _ArmOption:
    """An arm with a grasp whose key poses solve and whose straight lines are free (internal)."""

    arm: str
    index: int
    grasp: Grasp
    q_pregrasp: FloatArray
    q_grasp: FloatArray
    q_lift: FloatArray
    descend: tuple[FloatArray, ...]
    lift: tuple[FloatArray, ...]
    place: dict[tuple[float, float, float], _PlaceSolution] = dataclasses.field(default_factory=dict)


@dataclasses.dataclass(frozen=True)
class _Aside:
    """A bystander's move out of the way (internal): the selected objects whose way it
    keeps out of, a check that its new spot leaves the object it blocked what it lacked,
    and the selected objects still to place (the blocked one first), which a spot on the
    goal's own support must leave room for."""

    work_ids: tuple[str, ...]
    keeps: Callable[[Footprint, Support], bool] | None = None
    to_place: tuple[str, ...] = ()


@dataclasses.dataclass(frozen=True)
class _Carrier:
    """An arm that reaches a grasp of an object, for arranging placements (internal): the
    grasp pose by IK only, its configuration the seed for the place pose's."""

    arm: str
    grasp: Grasp
    q_lift: FloatArray


def _appearance(belief: Belief) -> FloatArray:
    """Percepts that do not change when an object is moved: its size and colour."""
    parts = [belief.values[p] for p in ("width", "height", "hue") if p in belief.values]
    return np.concatenate(parts) if parts else np.zeros(0)


def _appearance_cost(a: FloatArray, b: FloatArray) -> float:
    if len(a) != len(b) or len(a) < 2:
        return 0.0
    # Sizes in cm, the hue histogram's L1 distance in units of 0.4 (a different colour is ~2).
    return float(np.abs(a[:2] - b[:2]).sum() / 0.01 + np.abs(a[2:] - b[2:]).sum() / 0.4)


def match_tracks(tracks: Sequence[Track], state: WorldState, *, gate: float = 0.06) -> None:
    """Assign the state's beliefs to the tracks (by expected place and appearance, each
    within `gate` m of where its track expects it); a track left without one has lost sight."""
    beliefs = list(state.beliefs)
    for track in tracks:
        track.belief = None
    if not beliefs or not tracks:
        return
    cost = np.full((len(tracks), len(beliefs)), 1e6)
    for i, track in enumerate(tracks):
        for j, belief in enumerate(beliefs):
            d = track.distance(np.asarray(belief.values["location"], dtype=np.float64))
            a = _appearance_cost(track.appearance, _appearance(belief))
            if d <= gate and a <= 4.0:
                cost[i, j] = d / 0.02 + a
    rows, cols = linear_sum_assignment(cost)
    taken = set()
    for i, j in zip(rows, cols):
        if cost[i, j] < 1e6:
            _follow(tracks[i], beliefs[j])
            taken.add(j)
    # A dropped object may bounce or be flung off the way it was carried: one that is still
    # not found is the object that looks like it, if exactly one unclaimed object does (as a
    # person looks around the table for the green marker they dropped).
    for track in tracks:
        if track.belief is None and track.carried_xy is not None:
            alike = [j for j, b in enumerate(beliefs) if j not in taken and not b.merged
                     and _appearance_cost(track.appearance, _appearance(b)) <= 4.0]
            if len(alike) == 1:
                _follow(track, beliefs[alike[0]])
                taken.add(alike[0])


def _follow(track: Track, belief: Belief) -> None:
    """The track's object is `belief`: it is expected where that is seen."""
    track.belief = belief
    track.expected_xy = np.asarray(belief.values["location"], dtype=np.float64).copy()
    track.carried_xy = None


class PlacementRules:
    """The geometry of putting objects down, from the scenario and the execution's
    parameters alone: the supports and their fixtures, the turns tried, the clearances and
    the fingers' room. An execution follows these rules, and so does the check of a
    scene's room before it is executed (`executor.execution.room.scene_room`)."""

    def __init__(self, scenario: Any, params: ExecutionParams) -> None:
        self.scenario = scenario
        self.params = params

    def supports(self, shelf: ShelfPose) -> dict[str, Support]:
        """The surfaces objects rest on: the perceived shelf top and the table."""
        table = self.scenario.table
        return {
            "shelf": Support("shelf", Footprint(shelf.x, shelf.y, *self.scenario.shelf.size, shelf.yaw),
                             table.top_z + self.scenario.shelf.height),
            "table": Support("table", Footprint(table.center_xy[0], table.center_xy[1], *table.size), table.top_z),
        }

    def fixture_obstacles(self, support: Support, shelf: ShelfPose) -> list[Footprint]:
        """What a footprint on `support` must keep clear of besides the objects: the
        shelf's base on the table, the marker on the shelf (which perception needs to see)."""
        if support.name == "table":
            return [Footprint(shelf.x, shelf.y, *self.scenario.shelf.size, shelf.yaw)]
        return [_marker_footprint(self.scenario, shelf)]

    def flat_fixtures(self, support: Support, shelf: ShelfPose) -> list[Footprint]:
        """The fixtures on `support` that the fingers pass above: the shelf's marker."""
        return [] if support.name == "table" else [_marker_footprint(self.scenario, shelf)]

    def fit(self, hand: tuple[float, float, float, float, float] | None, obstacles: Sequence[Footprint],
            support: Support, shelf: ShelfPose) -> dict[str, Any]:
        """`choose_placement`'s geometric keywords: clearances, edge margin, the fingers and
        what they must clear (`obstacles` but the flat fixtures of `support`)."""
        pp = self.params.placement
        flat = self.flat_fixtures(support, shelf)
        return {"clearance": pp.clearance, "edge_margin": pp.edge_margin, "hand": hand,
                "hand_clearance": pp.hand_clearance, "hand_obstacles": [o for o in obstacles if o not in flat]}

    def presumed_hand(self, estimate: ObjectEstimate) -> tuple[float, float, float, float, float] | None:
        """The fingers of the object's first grasp (for an object not planned yet)."""
        try:
            grasp = grasp_candidates(estimate, self.params.grasp)[0]
        except GraspError:
            return None
        return grasp.hand_footprint(self.release_opening(grasp))

    def release_opening(self, grasp: Grasp) -> float:
        return min(grasp.opening, grasp.across + 2 * self.params.grasp.release_clearance)

    def turns(self, estimate: ObjectEstimate, support: Support, others: Sequence[ObjectEstimate] = ()) -> list[float]:
        """Yaw offsets tried at each candidate: the object as it lies, then squared with
        its support's edges (either way), then alongside the objects on that support
        (either way), then every 30 degrees. A long object in a crowded region may fit
        only one way: lined up with the edge or with its neighbour."""
        top = support.top
        beside = [o.yaw for o in others if o.support == support.name]
        yaws = [estimate.yaw, top.yaw, top.yaw + math.pi / 2]
        yaws += [y + k * math.pi / 2 for y in beside for k in (0, 1)]
        yaws += [top.yaw + k * math.pi / 6 for k in range(1, 6) if k != 3]
        turns: list[float] = []
        for yaw in yaws:
            turn = round(_half_turn(yaw - estimate.yaw), 3)
            # The footprint is symmetric: turns half a turn apart, or nearly equal, are one.
            if all(abs(_half_turn(turn - t)) > 0.05 for t in turns):
                turns.append(turn)
        return turns[: self.params.placement.max_turns]


class _Execution(PlacementRules):
    """The state of one execution (internal): world, simulator, perception, tracks."""

    def __init__(
        self,
        world: World,
        context: Context,
        goal: TaskGoal,
        task: str,
        *,
        seed: int,
        params: ExecutionParams,
        scene: PlanningScene,
        replay: Any,
    ) -> None:
        from executor.world.camera import Camera, make_perceiver

        super().__init__(world.scenario, params)
        self.world = world
        self.context = context
        self.goal = goal
        self.task = task
        self.task_spec = world.scenario.task(task)
        self.seed = seed
        self.scene = scene
        self.replay = replay
        self.rng = np.random.default_rng(seed)
        self.plan_counter = 0
        # Plans run so far (an object that failed is tried again after others moved).
        self.runs = 0
        # The selected objects not attempted yet: a placement should leave them room.
        self.pending: tuple[Track, ...] = ()
        self.issues: list[str] = []
        self.planning_s = 0.0
        self.simulated_s = 0.0
        self.simulation_wall_s = 0.0
        # The camera's injected faults draw from their own stream of the seed.
        self.camera = Camera(world, np.random.default_rng([seed, CAMERA_STREAM]))
        self.perceiver = make_perceiver(world, context, camera=self.camera)
        if replay is not None:
            replay.start()
        self.simulator = world.make_simulator(context)
        self.q_home = world.home_positions()
        self.shoulders = {arm: self.scene.shoulder(arm)[:2] for arm in world.arms}

    # --- Simulation and perception.

    def advance(self, t: float) -> None:
        t0 = time.perf_counter()
        start = self.context.get_time()
        self.simulator.AdvanceTo(t)
        self.simulation_wall_s += time.perf_counter() - t0
        self.simulated_s += self.context.get_time() - start

    def settle(self) -> None:
        t0 = time.perf_counter()
        start = self.context.get_time()
        self.world.settle(self.simulator, max_time=self.params.settle_time)
        self.simulation_wall_s += time.perf_counter() - t0
        self.simulated_s += self.context.get_time() - start

    def perceive(self) -> WorldState:
        """What the camera sees now; a lost frame is captured again.

        Raises:
            ExecutionFailure: at "perceive", when `capture_attempts` frames in a row were lost.
        """
        attempts = self.params.capture_attempts
        for attempt in range(attempts):
            frame = self.camera.capture(self.context)
            if frame is not None:
                break
            self.issues.append(f"camera: frame {self.camera.captured} lost at t = {self.context.get_time():.2f} s"
                               + ("; captured again" if attempt < attempts - 1 else ""))
        else:
            raise ExecutionFailure("perceive", f"the camera lost {attempts} frames in a row at t = "
                                   f"{self.context.get_time():.2f} s, so the scene was not seen")
        rgb, depth = frame
        state = self.perceiver.perceive(rgb, depth, time=self.context.get_time())
        for issue in state.issues:
            if issue not in self.issues:
                self.issues.append(issue)
        return state

    def shelf_of(self, state: WorldState) -> ShelfPose:
        pose = state.landmarks.get("shelf")
        if pose is None:
            raise ExecutionFailure("perceive", "the shelf marker was not seen, so the shelf's pose is unknown")
        return ShelfPose(*pose)

    # --- Tracking objects between perceptions.

    def truth_names(self, state: WorldState) -> dict[str, str]:
        """Belief id -> the simulator's name of the object (nearest, within 3 cm): grading only."""
        poses = {n: X.translation()[:2] for n, X in self.world.object_poses(self.context).items()}
        names = list(poses)
        beliefs = list(state.beliefs)
        if not names or not beliefs:
            return {}
        cost = np.array([[np.hypot(*(b.values["location"] - poses[n])) for n in names] for b in beliefs])
        rows, cols = linear_sum_assignment(np.where(cost <= 0.03, cost, 1e6))
        return {beliefs[r].id: names[c] for r, c in zip(rows, cols) if cost[r, c] <= 0.03}

    # --- Planning one pick-and-place.

    def plan(self, target: Track, state: WorldState, *, allow_relay: bool = True,
             aside: _Aside | None = None) -> PickPlacePlan:
        """Choose grasp, arm and placement and plan the timed motion; when no arm reaches
        both the object and the goal's region, a relay: a place in between from which the
        other arm can take it to the goal. A grasp whose motion cannot be planned gives way
        to the next one. With `aside`, the object is a bystander to be put out of the way
        (`choose_aside`)."""
        shelf = self.shelf_of(state)
        shelf_tuple = (shelf.x, shelf.y, shelf.yaw)
        grasp_params = self.params.grasp
        try:
            estimate = estimate_object(target.belief, self.scenario, shelf_tuple, params=grasp_params)
            grasps = grasp_candidates(estimate, grasp_params)
        except GraspError as err:
            raise ExecutionFailure("grasp", str(err)) from None
        others = [
            estimate_object(b, self.scenario, shelf_tuple, params=grasp_params)
            for b in state.beliefs
            if b.id != target.belief.id
        ]
        obstacles = tuple(o.obstacle() for o in others)
        q_start = self.world.command_source.desired_state(self.context)[: len(self.q_home)]
        self.scene.set_shelf(shelf)
        excluded: set[tuple[str, int]] = set()
        errors: list[str] = []
        stage = "path"
        for _ in range(self.params.grasp_rounds):
            try:
                options = self.arm_options(estimate, grasps, shelf, q_start, obstacles, excluded)
            except ExecutionFailure:
                if errors:
                    break
                raise
            relay = False
            # Only one arm reaches the object: the other may reach the goal's region, so
            # give up on the first sooner.
            relay_possible = allow_relay and aside is None and {o.arm for o in options} != set(self.world.arms)
            try:
                if aside is not None:
                    placement, option, turn = self.choose_aside(estimate, options, others, shelf, q_start, aside)
                else:
                    placement, option, turn = self.choose_place(
                        estimate, options, others, shelf, q_start,
                        max_unreachable=self.params.placement.reach_checks_before_relay if relay_possible else None,
                    )
            except ExecutionFailure as err:
                if not relay_possible:
                    raise
                try:
                    placement, option, turn = self.choose_relay(estimate, options, others, shelf, q_start)
                except ExecutionFailure as relay_err:
                    raise ExecutionFailure("place", f"{err.reason}; {relay_err.reason}") from None
                relay = True
            # The arm with the shorter motion first; the other arm when its path fails.
            key = _key(placement.footprint)
            for opt in [option] + [o for o in options if o is not option and key in o.place]:
                self.plan_counter += 1
                try:
                    moves = self.moves(opt, opt.place[key], estimate, placement, obstacles, q_start, shelf)
                    motion = plan_motion(self.scene, opt.arm, q_start, moves, shelf=shelf,
                                         seed=self.seed * 1000 + self.plan_counter)
                except PlanningError as err:
                    errors.append(f"{opt.arm} arm: {err}")
                    stage = stage_of(err)
                    excluded.add((opt.arm, opt.index))
                    continue
                return PickPlacePlan(opt.arm, estimate, opt.grasp, placement, turn, motion, q_start, relay)
        raise ExecutionFailure(stage, "; ".join(errors))

    def arm_options(
        self,
        estimate: ObjectEstimate,
        grasps: list[Grasp],
        shelf: ShelfPose,
        q_start: FloatArray,
        obstacles: tuple[Obstacle, ...],
        excluded: set[tuple[str, int]] = frozenset(),
    ) -> list[_ArmOption]:
        """For each arm (nearest shoulder first), the first grasp (not `excluded`) whose
        pre-grasp, grasp and lift poses solve."""
        arms = sorted(self.world.arms, key=lambda a: float(np.hypot(*(np.asarray(estimate.p_W) - self.shoulders[a]))))
        options, reasons = [], []
        for arm in arms:
            for index, grasp in enumerate(grasps):
                if (arm, index) in excluded:
                    continue
                option, reason = self.grasp_option(arm, index, grasp, estimate, shelf, q_start, obstacles)
                if option is not None:
                    options.append(option)
                    break
                reasons.append(reason)
        if not options:
            raise ExecutionFailure("ik", "no arm reaches a grasp of the object: " + "; ".join(reasons[:4]))
        return options

    def grasp_option(
        self,
        arm: str,
        index: int,
        grasp: Grasp,
        estimate: ObjectEstimate,
        shelf: ShelfPose,
        q_seed: FloatArray,
        obstacles: tuple[Obstacle, ...],
    ) -> tuple[_ArmOption | None, str]:
        """The arm's pre-grasp, grasp and lift configurations for a grasp and the straight
        lines between them, or why not."""
        gp = self.params.grasp
        with_target = SceneState(obstacles + (estimate.obstacle(),))
        without_target = SceneState(obstacles)
        held = SceneState(obstacles, grasp.held(shrink=self.params.held_shrink))
        pre = self.scene.solve_ik(arm, grasp.pregrasp(gp), shelf=shelf, q_seed=q_seed,
                                  opening=grasp.opening, state=with_target)
        if not pre.success:
            return None, f"{arm} pre-grasp: {pre.reason}"
        at = self.scene.solve_ik(arm, grasp.X_WG, shelf=shelf, q_seed=pre.q, opening=grasp.opening,
                                 state=without_target, restarts=0)
        if not at.success:
            return None, f"{arm} grasp: {at.reason}"
        lift = self.scene.solve_ik(arm, grasp.lifted(gp), shelf=shelf, q_seed=at.q,
                                   opening=grasp.across, state=held, restarts=0)
        if not lift.success:
            return None, f"{arm} lift: {lift.reason}"
        descend = self.line(arm, pre.q, at.q, grasp.pregrasp(gp), grasp.X_WG, grasp.opening, without_target, shelf)
        if isinstance(descend, str):
            return None, f"{arm} descend: the straight line down to the grasp collides ({descend})"
        up = self.line(arm, at.q, lift.q, grasp.X_WG, grasp.lifted(gp), grasp.across, held, shelf,
                       command=grasp.closed)
        if isinstance(up, str):
            return None, f"{arm} lift: the straight line up from the grasp collides ({up})"
        return _ArmOption(arm, index, grasp, pre.q, at.q, lift.q, descend, up), ""

    def line(
        self,
        arm: str,
        qa: FloatArray,
        qb: FloatArray,
        Xa: RigidTransform,
        Xb: RigidTransform,
        opening: float,
        state: SceneState,
        shelf: ShelfPose,
        *,
        command: float | None = None,
    ) -> tuple[FloatArray, ...] | str:
        """Via points (the arm's 9 rows, fingers at `command`, default `opening`) keeping the
        gripper on the straight line Xa -> Xb, or why there are none: what the line meets
        (checked with the fingers at `opening`)."""
        try:
            via = straight_line_via(self.scene, arm, qa, qb, Xa, Xb, shelf=shelf, opening=opening, state=state)
        except PlanningError as err:
            return err.reason
        rows = self.scene.arm_rows(arm)
        polyline = np.array([q[rows] for q in [qa, *via, qb]])
        polyline[:, 7:] = 0.5 * opening
        self.scene.set_state(state, arm)
        valid = self.scene.arm_validity(arm, qa)
        step = self.params.motion.planner.edge_step / 2
        if not all(edge_is_free(a, b, valid, step=step) for a, b in zip(polyline[:-1], polyline[1:])):
            return first_contact(self.scene, arm, qa, polyline, valid)
        polyline[:, 7:] = 0.5 * (opening if command is None else command)
        return tuple(polyline[1:-1])

    def choose_place(
        self,
        estimate: ObjectEstimate,
        options: list[_ArmOption],
        others: list[ObjectEstimate],
        shelf: ShelfPose,
        q_start: FloatArray,
        *,
        max_unreachable: int | None = None,
        leave_room: bool = True,
    ) -> tuple[Placement, _ArmOption, float]:
        """The placement (prototype first, then by activation; with `leave_room`, those
        that leave the objects still to do a free spot first) and the arm that reaches it
        with the shortest motion; give up after `max_unreachable` unreachable candidates
        (default `PlacementParams.max_reach_checks`)."""
        candidates = self.goal_candidates(shelf)
        support = self.target_support(shelf)
        first = None
        if leave_room:
            first = self.arrange(estimate, options, others, shelf, candidates, support)
            candidates = self.leave_room(estimate, self.hand_of(options), candidates, support, others, shelf)
        return self.place_among(estimate, options, others, shelf, q_start, candidates, support,
                                max_unreachable=max_unreachable, first=first)

    def arrange(
        self,
        estimate: ObjectEstimate,
        options: list[_ArmOption],
        others: list[ObjectEstimate],
        shelf: ShelfPose,
        candidates: list[PlacementCandidate],
        support: Support,
    ) -> Placement | None:
        """Where to put the object so that the next objects still to do fit after it, each
        at a spot that an arm able to take it reaches: the object's spot in the first order
        of them that fits them all, put down in thought one after another at the first free
        spot an arm reaches (its place pose by IK, a cheap screen); None when nothing is
        still to do, when the next objects are carried by the same arms as this one (then
        room alone decides, `leave_room`), or when no order fits them all.

        Room alone is not enough where the arms reach different parts of the region: the
        first object put down on the half of the shelf that only the arm holding the next
        one reaches leaves the next no spot, though the other way round both fit.
        """
        pp = self.params.placement
        pending = {t.belief.id for t in self.pending if t.belief is not None}
        later = [o for o in others if o.belief_id in pending][: max(pp.arrange_objects - 1, 0)]
        if not later:
            return None
        everything = [estimate] + others
        carriers = {estimate.belief_id: [_Carrier(o.arm, o.grasp, o.q_lift) for o in options]}
        for item in later:
            carriers[item.belief_id] = self.carriers(item, [o for o in everything if o is not item], shelf)
        # Objects carried by the same arms reach the same spots: room alone (`leave_room`)
        # decides among them; one that no arm takes holds no spot.
        arms = {o.arm for o in options}
        items = [estimate] + [o for o in later if carriers[o.belief_id]
                              and {c.arm for c in carriers[o.belief_id]} != arms]
        if len(items) < 2:
            return None
        fixtures = self.fixture_obstacles(support, shelf)

        def put(item: ObjectEstimate, moved: dict[str, ObjectEstimate]) -> Placement:
            # The first free spot an arm that takes `item` reaches, the objects of `moved`
            # where they were put down in thought, the others where they are.
            around = [moved.get(o.belief_id, o) for o in everything if o.belief_id != item.belief_id]
            obstacles = [o.footprint() for o in around] + fixtures
            arms = carriers[item.belief_id]
            return choose_placement(
                candidates, item.footprint(), [support], obstacles,
                reachable=lambda placed, sup: self.reaches_place(arms, item, placed, sup, around, shelf),
                max_reach_checks=pp.arrange_reach_checks, turns=self.turns(item, support, around),
                **self.fit(self.hand_of(arms), obstacles, support, shelf))

        try:
            # A next object whose arms reach no free spot even before anything moves (it
            # needs a relay, or the region is full) fails every order: the usual search
            # decides. The object being placed is tried alone by the first order.
            for item in items[1:]:
                put(item, {})
        except PlanningError:
            return None
        for order in itertools.permutations(items):
            moved: dict[str, ObjectEstimate] = {}
            spots: dict[str, Placement] = {}
            try:
                for item in order:
                    spots[item.belief_id] = spot = put(item, moved)
                    moved[item.belief_id] = dataclasses.replace(
                        item, p_W=(spot.footprint.x, spot.footprint.y), yaw=spot.footprint.yaw,
                        support=support.name, support_z=support.z)
            except PlanningError:
                if not moved:
                    return None  # the object being placed fits nowhere its arms reach
                continue
            return spots[estimate.belief_id]
        return None

    def carriers(self, estimate: ObjectEstimate, around: Sequence[ObjectEstimate], shelf: ShelfPose) -> list[_Carrier]:
        """The arms that reach the object's first grasp from home, among `around` (the
        grasp pose by IK only: a cheap screen)."""
        try:
            grasp = grasp_candidates(estimate, self.params.grasp)[0]
        except GraspError:
            return []
        free = SceneState(tuple(o.obstacle() for o in around))
        out = []
        for arm in self.world.arms:
            at = self.scene.solve_ik(arm, grasp.X_WG, shelf=shelf, q_seed=self.q_home, opening=grasp.opening,
                                     state=free, restarts=0, repair=False)
            if at.success:
                out.append(_Carrier(arm, grasp, at.q))
        return out

    def reaches_place(
        self,
        options: Sequence[_Carrier],
        estimate: ObjectEstimate,
        placed: Footprint,
        support: Support,
        around: Sequence[ObjectEstimate],
        shelf: ShelfPose,
    ) -> bool:
        """Whether an arm of `options` has a collision-free configuration that sets the
        object down at `placed` among `around` (the place pose only: a cheap screen)."""
        obstacles = tuple(o.obstacle() for o in around)
        for option in options:
            X_place = place_pose(option.grasp, [placed.x, placed.y], support.z, placed.yaw - estimate.yaw,
                                 self.params.grasp)
            held = SceneState(obstacles, option.grasp.held(shrink=self.params.held_shrink))
            if self.scene.solve_ik(option.arm, X_place, shelf=shelf, q_seed=option.q_lift, opening=option.grasp.across,
                                   state=held, restarts=0, repair=False).success:
                return True
        return False

    def choose_relay(
        self,
        estimate: ObjectEstimate,
        options: list[_ArmOption],
        others: list[ObjectEstimate],
        shelf: ShelfPose,
        q_start: FloatArray,
    ) -> tuple[Placement, _ArmOption, float]:
        """A spot near the robot's mid-plane where an arm that grasps the object can put it
        down, and from which the other arm can grasp it and reach a free placement of the
        goal (one arm alone cannot carry it there)."""
        pp = self.params.placement
        goal_support = self.target_support(shelf)
        try:
            around = [o.footprint() for o in others] + self.fixture_obstacles(goal_support, shelf)
            choose_placement(
                self.goal_candidates(shelf), estimate.footprint(), [goal_support], around,
                turns=self.turns(estimate, goal_support, others),
                **self.fit(self.hand_of(options), around, goal_support, shelf),
            )
        except PlanningError:
            # The caller's reason already counts the candidates; say only what it means here.
            raise ExecutionFailure("place", f"no relay helps: the goal's region on the {goal_support.name} has no "
                                   "free spot for the object, whichever arm carries it") from None
        grasping = {o.arm for o in options}
        receivers = [a for a in self.world.arms if a not in grasping]
        obstacles = tuple(o.obstacle() for o in others)
        errors = []
        onward_checks = [0]
        for support in self.supports(shelf).values():
            # A grid over the support, nearest the mid-plane first, then nearest the shoulders.
            grid = _support_grid(support, pp.relay_grid)
            grid = grid[np.abs(grid[:, 1]) < RELAY_BAND]
            # Not where hE already holds (on another surface, say): set down there, the
            # object would count as done and not be taken on.
            grid = grid[~satisfies_placement(self.goal.expectations, grid, (shelf.x, shelf.y, shelf.yaw))]
            order = np.lexsort((grid[:, 0], np.round(np.abs(grid[:, 1]), 2)))
            candidates = [PlacementCandidate(grid[k].copy(), 0.0, 0.0) for k in order]

            def onward(placed: Footprint, sup: Support) -> bool:
                # From the relay spot, the other arm must reach a grasp and a goal placement
                # (with the footprint grown by `relay_margin`, when it is set).
                grow = 2 * pp.relay_margin
                moved = dataclasses.replace(estimate, p_W=(placed.x, placed.y), yaw=placed.yaw, support=sup.name,
                                            support_z=sup.z, length=estimate.length + grow,
                                            width=estimate.width + grow)
                for arm in receivers:
                    for index, grasp in enumerate(grasp_candidates(moved, self.params.grasp)[:3]):
                        option, _ = self.grasp_option(arm, index, grasp, moved, shelf, self.q_home, obstacles)
                        if option is None:
                            continue
                        # Only a few spots get the (costly) onward check: the goal's region is
                        # the same from every relay spot.
                        onward_checks[0] += 1
                        if onward_checks[0] > pp.relay_onward_checks:
                            raise _StopSearch()
                        try:
                            self.choose_place(moved, [option], others, shelf, self.q_home, leave_room=False)
                        except ExecutionFailure:
                            break
                        return True
                return False

            try:
                return self.place_among(estimate, options, others, shelf, q_start, candidates, support, also=onward)
            except ExecutionFailure as err:
                errors.append(err.reason)
            except _StopSearch:
                errors.append(f"from the first {pp.relay_onward_checks} relay spots the other arm reaches no free "
                              "goal placement")
                break
        raise ExecutionFailure(
            "place", "no arm reaches both the object and the goal's region, and no relay spot is free from which "
            "the other arm reaches the goal: " + "; ".join(errors))

    def make_room(self, track: Track, tracks: list[Track], work: Sequence[Track], failure: ExecutionFailure,
                  *, tried: Sequence[str] = ()) -> MovedAside | None:
        """Move one bystander (an object the goal does not select) out of the way of a
        selected object that found no free spot in the goal's region ("place") or no grasp
        its fingers get down to ("ik"): the first, by `blockers`, without which the object
        would have that spot or grasp, and which an arm can put out of the way
        (`choose_aside`). None when no bystander helps or none can be moved; else what was
        moved, or how moving it failed. Bystanders of `tried` (belief ids) are not moved again."""
        state = self.perceive()
        match_tracks(tracks, state)
        if track.belief is None:
            return None
        shelf = self.shelf_of(state)
        estimates = self.estimates(state, shelf)
        target = estimates.get(track.belief.id)
        if target is None:
            return None
        work_ids = sorted(t.belief.id for t in work if t.belief is not None)
        by_id = {t.belief.id: t for t in tracks if t.belief is not None}
        bystanders = [estimates[i] for i in estimates if i in by_id and i not in work_ids and by_id[i].id not in tried
                      and not by_id[i].belief.merged and not self.goal.evaluate_criteria(by_id[i].belief).satisfied]
        others = [e for i, e in estimates.items() if i != target.belief_id]
        q_start = self.world.command_source.desired_state(self.context)[: len(self.q_home)]
        reasons = []
        for blocker in self.blockers(target, bystanders, others, failure.stage, shelf, q_start):
            aside = by_id[blocker.belief_id]
            keeps = None
            if failure.stage == "ik":
                keeps = self.keeps_grasp(target, blocker, others, shelf, q_start)
            t_plan = time.perf_counter()
            try:
                to_place = (track.belief.id,) + tuple(t.belief.id for t in self.pending if t.belief is not None)
                plan = self.plan(aside, state, allow_relay=False, aside=_Aside(tuple(work_ids), keeps, to_place))
            except ExecutionFailure as err:
                reasons.append(f"{blocker.belief_id}: {err.reason}")
                continue
            finally:
                elapsed = time.perf_counter() - t_plan
                self.planning_s += elapsed
            if self.replay is not None:
                self.replay.mark_target(aside.id, plan.target, time=self.context.get_time(), aside=True)
            aside.moved = True
            slipped = self.run(plan)
            if slipped is None:
                aside.expected_xy = np.array(plan.target[:2])
            else:
                aside.carried_xy = self.hand_way(plan, aside.expected_xy)
            return MovedAside(id=aside.id, truth=aside.truth, for_id=track.id, blocked=failure.stage,
                              stage="done" if slipped is None else "grasp", reason=slipped or "",
                              arm=plan.arm, target=plan.target, planning_s=elapsed)
        if reasons:
            self.issues.append(f"no bystander could be moved out of {track.id}'s way: " + "; ".join(reasons))
        return None

    def keeps_grasp(self, target: ObjectEstimate, blocker: ObjectEstimate, others: list[ObjectEstimate],
                    shelf: ShelfPose, q_start: FloatArray) -> Callable[[Footprint, Support], bool]:
        """Whether `blocker`, put down at a spot, leaves `target` a grasp that an arm reaches."""
        grasps = grasp_candidates(target, self.params.grasp)
        around = tuple(o.obstacle() for o in others if o is not blocker)

        def keeps(placed: Footprint, support: Support) -> bool:
            moved = dataclasses.replace(blocker, p_W=(placed.x, placed.y), yaw=placed.yaw, support=support.name,
                                        support_z=support.z)
            try:
                self.arm_options(target, grasps, shelf, q_start, around + (moved.obstacle(),))
            except ExecutionFailure:
                return False
            return True

        return keeps

    def blockers(
        self,
        target: ObjectEstimate,
        bystanders: Sequence[ObjectEstimate],
        others: list[ObjectEstimate],
        stage: str,
        shelf: ShelfPose,
        q_start: FloatArray,
    ) -> list[ObjectEstimate]:
        """The bystanders without which `target` would have what it lacked, best first: for
        "place", a free spot in the goal's region where the bystander lies (the first in
        activation order first); for "ik", a grasp that an arm reaches (the nearest first).
        At most `PlacementParams.aside_candidates` are checked."""
        pp = self.params.placement
        found: list[tuple[float, ObjectEstimate]] = []
        if stage == "place":
            support = self.target_support(shelf)
            candidates = self.goal_candidates(shelf)
            fixtures = self.fixture_obstacles(support, shelf)
            size = 0.5 * math.hypot(target.length, target.width)
            hand = self.presumed_hand(target)
            # The freed spot must be one that an arm reaches with the object in hand: one that
            # takes it where it lies, or another after a relay.
            carriers = self.carriers(target, others, shelf)
            grasp = carriers[0].grasp if carriers else grasp_candidates(target, self.params.grasp)[0]
            carriers += [_Carrier(arm, grasp, self.q_home) for arm in self.world.arms
                         if arm not in {c.arm for c in carriers}]
            on_support = [b for b in bystanders if b.support == support.name]
            for bystander in on_support:
                reach = size + 0.5 * math.hypot(bystander.length, bystander.width) + pp.clearance
                near = [k for k, c in enumerate(candidates) if math.dist(c.p_W, bystander.p_W) < reach]
                if not near:
                    continue
                around = [o for o in others if o is not bystander]
                obstacles = [o.footprint() for o in around] + fixtures
                try:
                    spot = choose_placement(
                        [candidates[k] for k in near], target.footprint(), [support], obstacles,
                        reachable=lambda placed, sup: self.reaches_place(carriers, target, placed, sup, around, shelf),
                        max_reach_checks=pp.arrange_reach_checks, turns=self.turns(target, support, others),
                        **self.fit(hand, obstacles, support, shelf))
                except PlanningError:
                    continue
                found.append((next(k for k in near if candidates[k] is spot.candidate), bystander))
                if len(found) >= pp.aside_candidates:
                    break
        elif stage == "ik":
            grasps = grasp_candidates(target, self.params.grasp)
            around = target.footprint()
            near = sorted((b for b in bystanders if b.support == target.support
                           and around.overlaps(b.footprint(), clearance=2 * pp.aside_margin)),
                          key=lambda b: math.dist(b.p_W, target.p_W))
            for bystander in near[: pp.aside_candidates]:
                obstacles = tuple(o.obstacle() for o in others if o is not bystander)
                try:
                    self.arm_options(target, grasps, shelf, q_start, obstacles)
                except ExecutionFailure:
                    continue
                found.append((math.dist(bystander.p_W, target.p_W), bystander))
        return [b for _, b in sorted(found, key=lambda f: f[0])]

    def choose_aside(
        self,
        estimate: ObjectEstimate,
        options: list[_ArmOption],
        others: list[ObjectEstimate],
        shelf: ShelfPose,
        q_start: FloatArray,
        aside: _Aside,
    ) -> tuple[Placement, _ArmOption, float]:
        """A spot out of the way for a bystander (an object the goal does not select),
        nearest where it lies first: its footprint, turned any way, outside hE's region; its
        fingers' room away from the selected objects of `aside.work_ids`, so that it blocks
        neither their placement nor their grasp; and where `aside.keeps` holds. Spots off the
        relay band (near the mid-plane, where one arm hands an object to the other) come
        first, and on each a support other than the goal's first: the goal's support keeps
        its room for the work. A bystander that lies on the goal's support may also be moved
        along it, inside hE's region, to a spot that leaves room there for every object of
        `aside.to_place` (put down in thought, as `room` does): as a person pushes a book to
        the shelf's edge to make room on it."""
        pp = self.params.placement
        shelf_pose = (shelf.x, shelf.y, shelf.yaw)
        supports = self.supports(shelf)
        reach = 0.5 * math.hypot(estimate.length, estimate.width)
        ring = np.array([[math.cos(a), math.sin(a)] for a in np.linspace(0.0, 2 * math.pi, 12, endpoint=False)])
        work = [o for o in others if o.belief_id in set(aside.work_ids)]
        errors = []
        goal_support = self.target_support(shelf).name
        for in_band, name in itertools.product((False, True), sorted(supports, key=lambda n: n == goal_support)):
            support = supports[name]
            grid = _support_grid(support, pp.relay_grid)
            # Out of hE's region: the centre, and on the goal's own support (where the
            # footprint would take the work's room) a ring at the footprint's half-diagonal.
            # On another support the region is not at stake: the table beside the shelf
            # keeps the shelf top's room, though hE, over (x, y) only, reaches over it.
            clear = (np.abs(grid[:, 1]) < RELAY_BAND) == in_band
            along = name == goal_support and estimate.support == name and bool(aside.to_place)
            if not along:
                clear &= ~satisfies_placement(self.goal.expectations, grid, shelf_pose)
            if name == goal_support and not along:
                for offset in (reach + pp.aside_margin) * ring:
                    clear &= ~satisfies_placement(self.goal.expectations, grid + offset, shelf_pose)
            for o in work:
                room = reach + 0.5 * math.hypot(o.length, o.width) + pp.aside_margin
                clear &= np.hypot(*(grid - np.asarray(o.p_W)).T) > room
            grid = grid[clear]
            if not len(grid):
                continue
            order = np.argsort(np.hypot(*(grid - np.asarray(estimate.p_W)).T), kind="stable")
            candidates = [PlacementCandidate(grid[k].copy(), 0.0, 0.0) for k in order]
            also = aside.keeps
            if along:
                also = self.leaves_room(estimate, others, aside, shelf)
            try:
                # The spots nearest may lie beyond the arm that holds it: more are checked.
                return self.place_among(estimate, options, others, shelf, q_start, candidates, support,
                                        also=also, max_unreachable=3 * pp.max_reach_checks)
            except ExecutionFailure as err:
                band = "near" if in_band else "off"
                errors.append(err.reason.replace("inside the goal's region", "out of the way") + f" ({band} the mid-plane)")
        raise ExecutionFailure("place", "no spot out of the goal's way is free and reachable for it: "
                               + "; ".join(errors))

    def leaves_room(self, estimate: ObjectEstimate, others: list[ObjectEstimate], aside: _Aside,
                    shelf: ShelfPose) -> Callable[[Footprint, Support], bool]:
        """A check of a spot for a bystander moved along the goal's support: with it there,
        every object of `aside.to_place` still fits the goal's region, put down in thought
        one after another (`executor.execution.room.fit_in_turn`); and `aside.keeps`, if any."""
        estimates = {o.belief_id: o for o in others}
        ids = [i for i in aside.to_place if i in estimates]
        candidates = self.goal_candidates(shelf)

        def check(placed: Footprint, support: Support) -> bool:
            if aside.keeps is not None and not aside.keeps(placed, support):
                return False
            moved = dataclasses.replace(estimate, p_W=(placed.x, placed.y), yaw=placed.yaw)
            return fit_in_turn(self, ids, {**estimates, estimate.belief_id: moved}, candidates, support,
                               shelf) == len(ids)

        return check

    def hand_of(self, options: Sequence[_ArmOption | _Carrier]) -> tuple[float, float, float, float, float] | None:
        """The open fingers' rectangle in the object's frame for the grasps of `options`
        (the widest when they differ)."""
        hands = [o.grasp.hand_footprint(self.release_opening(o.grasp)) for o in options]
        return max(hands, key=lambda h: h[3]) if hands else None

    def leave_room(
        self,
        estimate: ObjectEstimate,
        hand: tuple[float, float, float, float, float] | None,
        candidates: list[PlacementCandidate],
        support: Support,
        others: list[ObjectEstimate],
        shelf: ShelfPose,
    ) -> list[PlacementCandidate]:
        """`candidates` reordered so that those after which every object still to do has a
        free spot in the goal's region come first (each in activation order).

        See `leave_room_first`; the objects still to do are those of `pending`, each with
        its first grasp's fingers.
        """
        pp = self.params.placement
        pending = {t.belief.id for t in self.pending if t.belief is not None}
        later = [o for o in others if o.belief_id in pending]
        if not later or pp.room_checks <= 0:
            return candidates
        fixtures = self.fixture_obstacles(support, shelf)
        return leave_room_first(
            candidates,
            Fitting(estimate.footprint(), self.turns(estimate, support, others), hand),
            [Fitting(o.footprint(), self.turns(o, support, others), self.presumed_hand(o)) for o in later],
            support,
            [o.footprint() for o in others] + fixtures,
            [o.footprint() for o in others if o.belief_id not in pending] + fixtures,
            clearance=pp.clearance, hand_clearance=pp.hand_clearance, edge_margin=pp.edge_margin,
            room_margin=pp.room_margin, checks=pp.room_checks, flat=self.flat_fixtures(support, shelf),
        )

    def estimates(self, state: WorldState, shelf: ShelfPose) -> dict[str, ObjectEstimate]:
        """The perceived objects as manipulation sees them, by belief id (those that cannot
        be estimated left out)."""
        out = {}
        for belief in state.beliefs:
            try:
                out[belief.id] = estimate_object(belief, self.scenario, (shelf.x, shelf.y, shelf.yaw),
                                                 params=self.params.grasp)
            except GraspError:
                continue
        return out

    def room(self, work: Sequence[Track], state: WorldState) -> Room | None:
        """How many of the work fit, put down in thought in the learned and in the true
        region (`executor.execution.room`); None when the shelf was not seen."""
        try:
            shelf = self.shelf_of(state)
        except ExecutionFailure:
            return None
        estimates = self.estimates(state, shelf)
        ids = [t.belief.id for t in work if t.belief.id in estimates]
        try:
            learned = fit_in_turn(self, ids, estimates, self.goal_candidates(shelf), self.target_support(shelf), shelf)
        except ExecutionFailure:
            learned = 0  # hE has no location: no room anywhere
        # The true region is the simulator's, around the shelf where it truly stands.
        area = true_region(self.task_spec, self.scenario, self.world.shelf_pose(self.context))
        support = self.supports(shelf)["shelf" if self.task_spec.target == "shelf_top" else "table"]
        spots = true_region_candidates(area, depth=self.params.thresholds.clearly_distance)
        return Room(objects=len(work), learned_region=learned,
                    true_region=fit_in_turn(self, ids, estimates, spots, support, shelf))

    def goal_candidates(self, shelf: ShelfPose) -> list[PlacementCandidate]:
        """hE's placement candidates, prototype first, within the margin limit."""
        pp = self.params.placement
        try:
            # The same samples at every call of this execution, so that a relay's check of
            # the onward placement sees the candidates the onward plan will.
            candidates = placement_candidates(self.goal.expectations, (shelf.x, shelf.y, shelf.yaw),
                                              rng=np.random.default_rng(self.seed),
                                              samples_per_model=pp.samples_per_model)
        except PlanningError as err:
            raise ExecutionFailure("place", err.reason) from None
        # Candidates well inside the learned region first (both in activation order): the
        # object lands a few millimetres off its target, and should still be clearly in.
        inside = [c for c in candidates if c.margin <= pp.preferred_margin]
        return inside + [c for c in candidates if pp.preferred_margin < c.margin <= pp.max_margin]

    def place_among(
        self,
        estimate: ObjectEstimate,
        options: list[_ArmOption],
        others: list[ObjectEstimate],
        shelf: ShelfPose,
        q_start: FloatArray,
        candidates: list[PlacementCandidate],
        support: Support,
        *,
        also: Callable[[Footprint, Support], bool] | None = None,
        max_unreachable: int | None = None,
        first: Placement | None = None,
    ) -> tuple[Placement, _ArmOption, float]:
        """The first candidate on `support` that is free and that an arm option reaches (and
        that passes `also`), with the arm of the shortest motion; `first` (a spot and turn
        from `arrange`) before all of them."""
        pp = self.params.placement
        obstacles = [o.footprint() for o in others] + self.fixture_obstacles(support, shelf)
        reached: dict[tuple[float, float, float], _ArmOption] = {}

        # Arms that cannot reach a spot at all (not merely collide there): other turns of the
        # object at the same spot are not tried with them.
        beyond: dict[tuple[float, float], set[str]] = {}

        def reachable(placed: Footprint, sup: Support) -> bool:
            turn = placed.yaw - estimate.yaw
            spot = (round(placed.x, 6), round(placed.y, 6))
            unreachable = beyond.setdefault(spot, set())
            best = None
            # The arm whose shoulder is nearest first; another arm only when that one fails,
            # or when it is about as near (then the shorter motion decides).
            by_reach = sorted(options, key=lambda o: float(np.hypot(placed.x - self.shoulders[o.arm][0],
                                                                    placed.y - self.shoulders[o.arm][1])))
            nearest = None
            for option in by_reach:
                reach = float(np.hypot(placed.x - self.shoulders[option.arm][0], placed.y - self.shoulders[option.arm][1]))
                if best is not None and reach > nearest + pp.similar_reach:
                    break
                if option.arm in unreachable:
                    continue
                solution = self.place_solution(option, placed, sup, turn, others, shelf)
                if isinstance(solution, str):
                    if solution == "out of reach":
                        unreachable.add(option.arm)
                    continue
                if nearest is None:
                    nearest = reach
                option.place[_key(placed)] = solution
                rows = self.scene.arm_rows(option.arm)[:7]
                length = (joint_distance(q_start[rows], option.q_pregrasp[rows])
                          + joint_distance(option.q_lift[rows], solution.q_preplace[rows])
                          + joint_distance(solution.q_retreat[rows], self.q_home[rows]))
                if best is None or length < best[0]:
                    best = (length, option)
            if best is None or (also is not None and not also(placed, sup)):
                return False
            reached[_key(placed)] = best[1]
            return True

        geometry = self.fit(self.hand_of(options), obstacles, support, shelf)
        placement = None
        if first is not None:
            try:
                placement = choose_placement([first.candidate], estimate.footprint(), [support], obstacles,
                                             reachable=reachable, max_reach_checks=1,
                                             turns=[first.footprint.yaw - estimate.yaw], **geometry)
            except PlanningError:
                placement = None  # planned fully, the arranged spot fails: the usual order
        if placement is None:
            try:
                placement = choose_placement(
                    candidates, estimate.footprint(), [support], obstacles, reachable=reachable,
                    max_reach_checks=pp.max_reach_checks if max_unreachable is None else max_unreachable,
                    turns=self.turns(estimate, support, others), **geometry,
                )
            except PlanningError as err:
                raise ExecutionFailure("place", f"{err.reason} on the {support.name}") from None
        option = reached[_key(placement.footprint)]
        return placement, option, placement.footprint.yaw - estimate.yaw

    def place_solution(
        self,
        option: _ArmOption,
        placed: Footprint,
        support: Support,
        turn: float,
        others: list[ObjectEstimate],
        shelf: ShelfPose,
    ) -> _PlaceSolution | str:
        """IK for the place, pre-place and retreat poses of one arm option, and the free
        straight lines down to the place and back up; or why not: "out of reach" when no
        configuration reaches the place pose, "blocked" otherwise."""
        gp = self.params.grasp
        grasp = option.grasp
        arm = option.arm
        X_place = place_pose(grasp, [placed.x, placed.y], support.z, turn, gp)
        X_pre = RigidTransform(X_place.rotation(), X_place.translation() + [0.0, 0.0, gp.approach_height])
        obstacles = tuple(o.obstacle() for o in others)
        held = SceneState(obstacles, grasp.held(shrink=self.params.held_shrink))
        free = SceneState(obstacles)
        # Holding, the fingers rest on the object's sides (`across`), not where commanded.
        # Many candidates are screened: no slow repair of colliding solutions here.
        at = self.scene.solve_ik(arm, X_place, shelf=shelf, q_seed=option.q_lift, opening=grasp.across, state=held,
                                 restarts=1, repair=False)
        if not at.success:
            # Colliding with its own body is as good as out of reach; other turns won't help.
            blocked = at.reason.startswith("every configuration") and "the robot itself" not in at.reason
            return "blocked" if blocked else "out of reach"
        # Open fingers around the placed object must not touch the others.
        release = self.release_opening(grasp)
        released = at.q.copy()
        released[self.scene.arm_rows(arm)[7:]] = 0.5 * release
        self.scene.set_state(free, arm)
        if not self.scene.is_free(released):
            return "blocked"
        pre = self.scene.solve_ik(arm, X_pre, shelf=shelf, q_seed=at.q, opening=grasp.across, state=held, restarts=0)
        if not pre.success:
            return "blocked"
        retreat = self.scene.solve_ik(arm, X_pre, shelf=shelf, q_seed=at.q, opening=release, state=free, restarts=0)
        if not retreat.success:
            return "blocked"
        lower = self.line(arm, pre.q, at.q, X_pre, X_place, grasp.across, held, shelf, command=grasp.closed)
        if isinstance(lower, str):
            return "blocked"
        up = self.line(arm, at.q, retreat.q, X_place, X_pre, release, free, shelf)
        if isinstance(up, str):
            return "blocked"
        return _PlaceSolution(at.q, pre.q, retreat.q, lower, up)

    def target_support(self, shelf: ShelfPose) -> Support:
        """The support hE expects: the shelf top when the prototype of hE's location models
        lies on the perceived shelf, else the table."""
        supports = self.supports(shelf)
        prototype = _location_prototype(self.goal.expectations, shelf)
        if prototype is None:
            raise ExecutionFailure("place", "the goal expects no location (hE has no location or shelf_location model)")
        return supports["shelf"] if supports["shelf"].top.contains_points(prototype[None])[0] else supports["table"]

    def moves(
        self,
        option: _ArmOption,
        solution: _PlaceSolution,
        estimate: ObjectEstimate,
        placement: Placement,
        obstacles: tuple[Obstacle, ...],
        q_start: FloatArray,
        shelf: ShelfPose,
    ) -> list[Move]:
        """The pick-and-place as moves of the arm's 9 rows."""
        mp, gp = self.params.motion, self.params.grasp
        arm, grasp = option.arm, option.grasp
        rows = self.scene.arm_rows(arm)

        def row(q: FloatArray, opening: float) -> FloatArray:
            out = q[rows].copy()
            out[7:] = 0.5 * opening
            return out

        held = grasp.held(shrink=self.params.held_shrink)
        free = SceneState(obstacles)
        carrying = SceneState(obstacles, held)
        placed = Obstacle("placed", (placement.footprint.x, placement.footprint.y,
                                     placement.support.z + 0.5 * estimate.height),
                          (placement.footprint.length, placement.footprint.width, estimate.height),
                          placement.footprint.yaw)
        release = self.release_opening(grasp)
        home_opening = float(self.q_home[rows[7:]].sum())
        turn = placement.footprint.yaw - estimate.yaw
        X_place = place_pose(grasp, [placement.footprint.x, placement.footprint.y], placement.support.z, turn, gp)
        X_preplace = RigidTransform(X_place.rotation(), X_place.translation() + [0.0, 0.0, gp.approach_height])
        with_target = SceneState(obstacles + (estimate.obstacle(),))
        ready = self.scene.ready.get(arm)

        def via_ready(opening: float) -> tuple[FloatArray, ...]:
            if ready is None:
                return ()
            out = ready.copy()
            out[7:] = 0.5 * opening
            return (out,)

        # Transit over the top: rise to the higher of the two ends, cross, then descend.
        X_lift = grasp.lifted(gp)
        z_carry = max(X_lift.translation()[2], X_preplace.translation()[2])
        carry_via = []
        for q_seed, X in ((option.q_lift, X_lift), (solution.q_preplace, X_preplace)):
            if X.translation()[2] < z_carry - 0.01:
                X_high = RigidTransform(X.rotation(), [*X.translation()[:2], z_carry])
                high = self.scene.solve_ik(arm, X_high, shelf=shelf, q_seed=q_seed, opening=grasp.across,
                                           state=carrying, restarts=0)
                if high.success:
                    carry_via.append(row(high.q, grasp.closed))
        return [
            Move("open", row(q_start, grasp.opening), with_target, mp.finger_speed),
            Move("approach", row(option.q_pregrasp, grasp.opening), with_target, mp.transit_speed, plan=True,
                 via=via_ready(grasp.opening)),
            Move("descend", row(option.q_grasp, grasp.opening), free, mp.contact_speed, via=option.descend),
            Move("close", row(option.q_grasp, grasp.closed), free, mp.finger_speed, dwell=0.3, check=False),
            Move("lift", row(option.q_lift, grasp.closed), carrying, mp.contact_speed, via=option.lift,
                 check_opening=grasp.across),
            Move("transit", row(solution.q_preplace, grasp.closed), carrying, mp.transit_speed, plan=True,
                 via=tuple(carry_via), check_opening=grasp.across),
            Move("lower", row(solution.q_place, grasp.closed), carrying, mp.contact_speed, via=solution.lower,
                 check_opening=grasp.across),
            Move("release", row(solution.q_place, release), free, mp.finger_speed, dwell=0.3, check=False),
            Move("retreat", row(solution.q_retreat, release), free, mp.contact_speed, via=solution.retreat),
            Move("return", row(self.q_home, release), SceneState(obstacles + (placed,)), mp.transit_speed, plan=True,
                 via=via_ready(release)),
            Move("rest", row(self.q_home, home_opening), SceneState(obstacles + (placed,)), mp.finger_speed),
        ]

    # --- Running a plan.

    def hand_way(self, plan: PickPlacePlan, start_xy: FloatArray, *, points: int = 60) -> FloatArray:
        """Where the hand carried the object in `plan` ((k, 2) points in W, from `start_xy`
        to the target): a dropped object lies somewhere under that way, which may bend far
        from the straight line (a hand takes the way by its own side)."""
        q = np.asarray(plan.q_start, dtype=np.float64).copy()
        rows = self.scene.arm_rows(plan.arm)
        motion = plan.motion
        # Held from the lift to the release.
        held = (motion.path.t >= motion.starts["lift"]) & (motion.path.t <= motion.starts["release"])
        carried = motion.path.q[held]
        samples = carried[np.linspace(0, len(carried) - 1, min(points, len(carried))).astype(int)]
        way = [np.asarray(start_xy, dtype=np.float64)]
        for q_arm in samples:
            q[rows] = q_arm
            way.append(self.scene.gripper_pose(plan.arm, q).translation()[:2])
        way.append(np.array(plan.target[:2]))
        return np.array(way)

    def finger_opening(self, arm: str) -> float:
        q = self.world.robot_positions(self.context)
        return float(q[self.world.command_rows(arm)[7:]].sum())

    def run(self, plan: PickPlacePlan) -> str | None:
        """Simulate a plan; None when it went through, else why the grasp failed (the arm
        is then back at home and the fingers open)."""
        self.runs += 1
        motion = plan.motion
        t0 = self.context.get_time() + self.params.start_delay
        trajectory = to_piecewise_polynomial(dataclasses.replace(motion.path, t=motion.path.t + t0))
        self.world.set_trajectory(self.context, trajectory, arm=plan.arm)
        grasp = plan.grasp
        # Held: the fingers stopped at the object's sides; empty: they closed past them.
        threshold = grasp.closed + 0.5 * (grasp.across - grasp.closed)
        for check, what in (("lift", "after lifting"), ("lower", "on arrival at the place")):
            self.advance(t0 + motion.ends[check])
            opening = self.finger_opening(plan.arm)
            if opening < threshold:
                reason = (f"the fingers closed to {opening * 100:.1f} cm {what} (the object is "
                          f"{grasp.across * 100:.1f} cm across): the grasp slipped or dropped it")
                self.recover(plan)
                return reason
        self.advance(t0 + motion.duration)
        return None

    def clear_of(self, arm: str, q: FloatArray, obstacles: tuple[Obstacle, ...]) -> tuple[Obstacle, ...]:
        """The obstacles that the robot at `q` does not overlap (all of them when `q`
        collides without any)."""
        self.scene.set_state(SceneState(), arm)
        if not self.scene.is_free(q):
            return obstacles
        self.scene.set_state(SceneState(obstacles), arm)
        if self.scene.is_free(q):
            return obstacles
        kept = []
        for obstacle in obstacles:
            self.scene.set_state(SceneState((obstacle,)), arm)
            if self.scene.is_free(q):
                kept.append(obstacle)
        return tuple(kept)

    def recover(self, plan: PickPlacePlan) -> None:
        """After a failed grasp: open the fingers, back off straight up, go home."""
        arm = plan.arm
        rows = self.scene.arm_rows(arm)
        q_now = self.world.robot_positions(self.context)
        q_command = q_now.copy()
        q_command[rows[7:]] = 0.5 * plan.grasp.opening
        try:
            state = self.perceive()
            shelf = self.shelf_of(state)
        except ExecutionFailure as err:
            raise _Abort(f"after a failed grasp the {arm} arm's way home is unknown: {err.reason}",
                         stage=err.stage) from None
        obstacles = tuple(estimate_object(b, self.scenario, (shelf.x, shelf.y, shelf.yaw)).obstacle()
                          for b in state.beliefs)
        X_now = self.scene.gripper_pose(arm, q_now)
        X_up = RigidTransform(X_now.rotation(), X_now.translation() + [0.0, 0.0, self.params.grasp.approach_height])
        up = self.scene.solve_ik(arm, X_up, shelf=shelf, q_seed=q_command, opening=plan.grasp.opening,
                                 state=SceneState())
        # The camera sees the arm, still down at the object, as objects: what the arm
        # occupies where the way home starts is the arm itself (or what slipped from it).
        obstacles = self.clear_of(arm, up.q if up.success else q_command, obstacles)
        moves = [Move("release", q_command[rows], SceneState(), self.params.motion.finger_speed, dwell=0.2,
                      check=False)]
        if up.success:
            moves.append(Move("back off", up.q[rows], SceneState(), self.params.motion.contact_speed, check=False))
        home = self.q_home[rows].copy()
        home[7:] = 0.5 * plan.grasp.opening
        moves.append(Move("home", home, SceneState(obstacles), self.params.motion.transit_speed, plan=True))
        moves.append(Move("rest", self.q_home[rows], SceneState(obstacles), self.params.motion.finger_speed))
        t_plan = time.perf_counter()
        self.plan_counter += 1
        try:
            motion = plan_motion(self.scene, arm, q_command, moves, shelf=shelf, seed=self.seed * 1000 + self.plan_counter)
        except PlanningError as err:
            raise _Abort(f"the {arm} arm could not return home after a failed grasp: {err}") from None
        finally:
            self.planning_s += time.perf_counter() - t_plan
        t0 = self.context.get_time() + self.params.start_delay
        trajectory = to_piecewise_polynomial(dataclasses.replace(motion.path, t=motion.path.t + t0))
        self.world.set_trajectory(self.context, trajectory, arm=arm)
        self.advance(t0 + motion.duration)
        self.settle()


class _StopSearch(Exception):
    """Ends a relay search that has checked enough spots (internal)."""


class _Abort(Exception):
    """The execution cannot go on (the arm is stuck away from home); `stage` is the
    report's stage of the object it happened to ("path", or "perceive")."""

    def __init__(self, reason: str, *, stage: str = "path") -> None:
        super().__init__(reason)
        self.stage = stage


def _support_grid(support: Support, spacing: float) -> FloatArray:
    """Points (n, 2) in W of a grid over a support's top, `spacing` apart."""
    top = support.top
    u = np.arange(-0.5 * top.length, 0.5 * top.length + 1e-9, spacing)
    v = np.arange(-0.5 * top.width, 0.5 * top.width + 1e-9, spacing)
    return from_frame(top.pose, np.array([[a, b] for a in u for b in v]))


def _key(fp: Footprint) -> tuple[float, float, float]:
    return (round(fp.x, 6), round(fp.y, 6), round(fp.yaw, 6))


def _half_turn(angle: float) -> float:
    """An angle wrapped to (-pi/2, pi/2]: a footprint turned by pi is the same footprint."""
    wrapped = math.remainder(angle, math.pi)
    return math.pi / 2 if wrapped == -math.pi / 2 else wrapped


def _marker_footprint(scenario: Any, shelf: ShelfPose) -> Footprint:
    corners = marker_polygon(scenario, shelf)
    centre = corners.mean(axis=0)
    along_x, along_y = scenario.shelf.marker_size
    return Footprint(float(centre[0]), float(centre[1]), along_x, along_y, shelf.yaw)


def _location_prototype(expectations: Sequence[GoalTerm], shelf: ShelfPose) -> FloatArray | None:
    """Where hE's location models put their prototype in W (the shelf-frame model first)."""
    for percept in ("shelf_location", "location"):
        for term in expectations:
            if term.percept == percept:
                mean = term.model.mean_
                if percept == "shelf_location":
                    return from_frame((shelf.x, shelf.y, shelf.yaw), mean[None])[0]
                return np.asarray(mean, dtype=np.float64)
    return None


def execute_task(
    world: World,
    context: Context,
    goal: TaskGoal,
    task: str,
    *,
    seed: int,
    params: ExecutionParams = ExecutionParams(),
    scene: PlanningScene | None = None,
    replay: Any = None,
) -> ExecutionReport:
    """Carry out a learned goal in the scene held by `context`.

    Args:
        world: the simulated world.
        context: a root context with the scene laid out (e.g. `World.apply_layout`); it is
            simulated forward in place.
        goal: the learned goal (hC, hE).
        task: the task's name in the scenario, for the true predicate (grading).
        seed: seeds every random choice (placement sampling, IK restarts, OMPL).
        params: execution parameters.
        scene: a planning scene of the world to reuse (built when None, ~0.5 s).
        replay: an `executor.execution.replay.ReplayRecorder` on the world's Meshcat, or None.

    Returns:
        The report: per selected object its stage, reason, attempts and both verdicts,
        the disturbed objects and the timing. When the camera lost every frame of the
        first perception (the scenario's `faults.dropped_frame_rate`), nothing was selected
        or moved and the report's `failure` says so.

    Raises:
        UnreachableGoalError: hE's location region lies beyond both arms (nothing is run).
    """
    wall0 = time.perf_counter()
    if scene is None:
        scene = PlanningScene(world.scenario, params=params.motion, seed=seed)
    else:
        scene.seed = seed
    check_goal_reachable(goal, scene)
    run = _Execution(world, context, goal, task, seed=seed, params=params, scene=scene, replay=replay)
    run.settle()
    try:
        state = run.perceive()
    except ExecutionFailure as err:
        # Nothing seen, nothing selected or moved: a report that says so (not a success).
        timing = ExecutionTiming(run.planning_s, run.simulated_s, run.simulation_wall_s, time.perf_counter() - wall0)
        # The true work is still the task's: none of it was done.
        unseen = tuple(
            ObjectResult(id="", truth=name, stage="not_selected", reason=f"the scene was not seen ({err.reason})",
                         attempts=0, relays=0, verdict_learned=FAILED, verdict_true=FAILED, margin=None,
                         signed_distance_m=None, selected=False, wanted=True)
            for name in sorted(true_work(world, context, run.task_spec))
        )
        return ExecutionReport(
            task=task, seed=seed, time_step=float(world.plant.time_step()), objects=unseen, skipped=(), disturbed=(),
            bystanders=len(world.object_poses(context)), issues=tuple(run.issues), timing=timing,
            failure=f"perceive: {err.reason}; nothing was selected or moved",
        )
    truth = run.truth_names(state)
    start_poses = {n: X.translation().copy() for n, X in world.object_poses(context).items()}
    wanted = true_work(world, context, run.task_spec)
    tracks = [
        Track(b.id, _appearance(b), np.asarray(b.values["location"], dtype=np.float64).copy(), b, truth.get(b.id))
        for b in state.beliefs
    ]
    if replay is not None:
        replay.draw_goal(goal, state.landmarks.get("shelf"), world.scenario, run.task_spec, world.shelf_pose(context))
    work, skipped = _select(goal, tracks, run.shoulders)
    missed = _missed(goal, wanted, work, tracks, skipped)
    skipped = [s for s in skipped if s.truth not in wanted]
    room = run.room(work, state)
    outcomes = {track.id: _Outcome() for track in work}
    asides: list[MovedAside] = []
    aborted = None
    # A first pass in order; then the objects that found no spot or grasp, while others
    # have moved since they failed (moving them may have made room).
    queue = list(work)
    for attempt_pass in range(1 + RETRY_PASSES):
        first = attempt_pass == 0
        for k, track in enumerate(queue):
            outcome = outcomes[track.id]
            if aborted is not None:
                if first:
                    outcome.fail(*aborted)
                continue
            run.pending = tuple(queue[k + 1:])
            outcome.fail("done", "")
            try:
                _attempt(run, track, tracks, work, state if first and k == 0 else None, outcome, asides)
            except ExecutionFailure as err:
                outcome.fail(err.stage, err.reason)
                outcome.failed_after = run.runs
                if err.stage == "place" and track.truth is not None:
                    outcome.room = true_room(world, context, track.truth, run.task_spec)
            except _Abort as err:
                outcome.fail(err.stage, str(err))
                aborted = (err.stage, f"not attempted: {err}")
        queue = [t for t in work if outcomes[t.id].stage in ("place", "ik") and outcomes[t.id].failed_after < run.runs]
        if not queue or aborted is not None:
            break
    results, disturbed, bystanders = _verify(run, work, missed, tracks, outcomes, start_poses, wanted)
    if replay is not None:
        replay.show_verdicts(results, {t.id: t.belief for t in tracks}, world.scenario.table.top_z,
                             time=context.get_time())
    timing = ExecutionTiming(run.planning_s, run.simulated_s, run.simulation_wall_s, time.perf_counter() - wall0)
    return ExecutionReport(
        task=task, seed=seed, time_step=float(world.plant.time_step()), objects=tuple(results),
        skipped=tuple(skipped), disturbed=tuple(disturbed), bystanders=bystanders, issues=tuple(run.issues),
        timing=timing, room=room, moved_aside=tuple(asides),
    )


@dataclasses.dataclass
class _Outcome:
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


def _select(
    goal: TaskGoal, tracks: list[Track], shoulders: dict[str, FloatArray]
) -> tuple[list[Track], list[Skipped]]:
    """The work: beliefs satisfying hC and not yet hE, nearest to a shoulder first."""
    work, skipped = [], []
    for track in tracks:
        belief = track.belief
        criteria = goal.evaluate_criteria(belief)
        if belief.merged:
            skipped.append(Skipped(belief.id, track.truth, "perception merged it with a touching object"))
        elif not criteria.satisfied:
            skipped.append(Skipped(belief.id, track.truth, f"not in the task: {rejection(goal.criteria, criteria)}"))
        elif goal.evaluate_expectations(belief).satisfied:
            skipped.append(Skipped(belief.id, track.truth, "already satisfies hE"))
        else:
            work.append(track)
    work.sort(key=lambda t: min(float(np.hypot(*(t.expected_xy - s))) for s in shoulders.values()))
    return work, skipped


def rejection(terms: Sequence[GoalTerm], evaluation: GoalEvaluation) -> str:
    """Which terms of hC (or hE) reject a belief, each with the concept it is and the
    belief's margin r there, e.g. "hC fails on height (concept c3 'marker or book', r = 1.62)"."""
    by_percept = {t.percept: t for t in terms}
    parts = []
    for result in evaluation.terms:
        if result.member:
            continue
        term = by_percept[result.percept]
        what = ("continuous model" if term.concept_id is None
                else f"concept {term.concept_id}" + (f" {term.label!r}" if term.label else ""))
        margin = "percept missing" if not math.isfinite(result.margin) else f"r = {result.margin:.2f}"
        parts.append(f"{result.percept} ({what}, {margin})")
    role = "hC" if terms and terms[0].role == CRITERION else "hE"
    return f"{role} fails on " + ", ".join(parts)


def true_work(world: World, context: Context, task: Any) -> frozenset[str]:
    """Ground truth, for grading: the objects the task's true predicate wants moved now
    (they qualify, lie at the task's source and are not yet in its target region)."""
    scenario, shelf = world.scenario, world.shelf_pose(context)
    return frozenset(t.name for t in world.object_truths(context)
                     if in_task(t, task, scenario, shelf) and not satisfies(t, task, scenario, shelf))


def _missed(
    goal: TaskGoal, wanted: frozenset[str], work: Sequence[Track], tracks: Sequence[Track],
    skipped: Sequence[Skipped],
) -> list[tuple[Track | None, str, str, tuple[str, ...]]]:
    """The true work the goal did not select: its track (None when no belief answers to
    it), its name, why it was not selected and the percepts of the hC terms that rejected
    it, in the order of the names."""
    selected = {t.truth for t in work}
    track_of = {t.truth: t for t in tracks if t.truth is not None}
    reason_of = {s.truth: s.reason for s in skipped if s.truth is not None}
    missed = []
    for name in sorted(wanted - selected):
        track = track_of.get(name)
        if track is None:
            missed.append((None, name, "perception did not see it (hidden, or merged with a touching object)", ()))
            continue
        rejected = () if track.belief.merged else goal.evaluate_criteria(track.belief).failed
        missed.append((track, name, reason_of[name], tuple(rejected)))
    return missed


def _attempt(
    run: _Execution,
    track: Track,
    tracks: list[Track],
    work: Sequence[Track],
    state: WorldState | None,
    outcome: _Outcome,
    asides: list[MovedAside],
) -> None:
    """Pick and place one object (`_handle`); when bystanders keep it from a spot or a
    grasp, move up to `make_room` of them out of its way (recorded in `asides`) and try
    again.

    Raises:
        ExecutionFailure: the stage and reason it could not be done.
    """
    moved: list[str] = []
    while True:
        try:
            _handle(run, track, tracks, state, outcome)
            return
        except ExecutionFailure as err:
            if err.stage not in ("place", "ik") or len(moved) >= run.params.make_room:
                raise
            aside = run.make_room(track, tracks, work, err, tried=moved)
            if aside is None:
                raise
            asides.append(aside)
            moved.append(aside.id)
            if aside.stage != "done":
                raise ExecutionFailure(err.stage, f"{err.reason}; moving {aside.id} out of its way failed: "
                                       f"{aside.reason}") from None
        state = None


def _handle(run: _Execution, track: Track, tracks: list[Track], state: WorldState | None, outcome: _Outcome) -> None:
    """Pick and place one object: relays when one arm cannot carry it all the way, new
    grasps after a slip or drop, until it is placed or `max_attempts` grasps failed.

    Raises:
        ExecutionFailure: the stage and reason it could not be done.
    """
    params = run.params
    failures = 0
    while True:
        if state is None:
            state = run.perceive()
            match_tracks(tracks, state)
        if track.belief is None:
            raise ExecutionFailure("perceive", "perception lost sight of the object")
        if outcome.attempts > 0 and run.goal.evaluate_expectations(track.belief).satisfied:
            return
        t_plan = time.perf_counter()
        try:
            plan = run.plan(track, state, allow_relay=outcome.relays < params.max_relays)
        finally:
            elapsed = time.perf_counter() - t_plan
            run.planning_s += elapsed
            outcome.planning_s.append(elapsed)
        outcome.attempts += 1
        outcome.arm, outcome.target, outcome.support = plan.arm, plan.target, plan.placement.support.name
        if run.replay is not None:
            run.replay.mark_target(track.id, plan.target, time=run.context.get_time(), relay=plan.relay)
        track.moved = True
        failure = run.run(plan)
        state = None
        if failure is None:
            track.expected_xy = np.array(plan.target[:2])
            if not plan.relay:
                return
            # Set down on the way: the other arm takes it from here.
            outcome.relays += 1
            continue
        # Slipped or dropped: it lies where it was, where it was going, or on the way.
        track.carried_xy = run.hand_way(plan, track.expected_xy)
        failures += 1
        if failures >= params.max_attempts:
            raise ExecutionFailure("grasp", f"every one of {failures} grasps failed; the last: {failure}")


def _verify(
    run: _Execution,
    work: list[Track],
    missed: Sequence[tuple[Track | None, str, str, tuple[str, ...]]],
    tracks: list[Track],
    outcomes: dict[str, _Outcome],
    start_poses: dict[str, FloatArray],
    wanted: frozenset[str],
) -> tuple[list[ObjectResult], list[Disturbance], int]:
    """Let everything settle, perceive again, grade each selected object and each object of
    the true work that was not selected against the learned goal and the true predicate,
    and find the other objects that moved."""
    world, params = run.world, run.params
    run.settle()
    unseen = None
    try:
        state = run.perceive()
        match_tracks(tracks, state, gate=0.08)
    except ExecutionFailure as err:
        unseen = err.reason
        for track in tracks:
            track.belief = None
    true_shelf = world.shelf_pose(run.context)
    truths = {t.name: t for t in world.object_truths(run.context)}

    def grade(belief: Belief | None, name: str | None) -> tuple[float | None, str, float | None, str]:
        margin = None if belief is None else float(run.goal.evaluate_expectations(belief).margin)
        d = None
        if name is not None and name in truths:
            d = target_signed_distance(truths[name], run.task_spec, world.scenario, true_shelf)
            d = float(d) if math.isfinite(d) else None
        return margin, learned_verdict(margin, params.thresholds), d, true_verdict(d, params.thresholds)

    results = []
    for track in work:
        outcome = outcomes[track.id]
        margin, v_learned, d, v_true = grade(track.belief, track.truth)
        stage, reason = outcome.stage, outcome.reason
        if stage == "done" and (v_learned not in SUCCESSES or v_true not in SUCCESSES):
            stage = "verify"
            r_text = "lost from view" if margin is None else f"r = {margin:.2f} ({v_learned})"
            if unseen is not None:
                r_text = f"not seen ({unseen})"
            d_text = "not resting on the target surface" if d is None else f"d = {d * 100:+.1f} cm ({v_true})"
            reason = f"after placing: learned goal {r_text}; true predicate {d_text}"
        results.append(ObjectResult(
            id=track.id, truth=track.truth, stage=stage, reason=reason, attempts=outcome.attempts,
            relays=outcome.relays, verdict_learned=v_learned, verdict_true=v_true, margin=margin,
            signed_distance_m=d, arm=outcome.arm, target=outcome.target, support=outcome.support,
            planning_s=tuple(outcome.planning_s), room_in_true_region=outcome.room, selected=True,
            wanted=None if track.truth is None else track.truth in wanted,
        ))
    for track, name, reason, rejected in missed:
        margin, v_learned, d, v_true = grade(None if track is None else track.belief, name)
        results.append(ObjectResult(
            id="" if track is None else track.id, truth=name, stage="not_selected", reason=reason, attempts=0,
            relays=0, verdict_learned=v_learned, verdict_true=v_true, margin=margin, signed_distance_m=d,
            selected=False, wanted=True, rejected_by=rejected,
        ))
    # The others: every object the robot did not set out to move (those it moved out of
    # the way are reported as such).
    handled = {t.truth for t in tracks if t.moved and t.truth is not None}
    end_poses = world.object_poses(run.context, include_hidden=True)
    disturbed = []
    for name, p0 in start_poses.items():
        if name in handled:
            continue
        moved = float(np.linalg.norm(end_poses[name].translation() - p0))
        if moved > params.disturbed_distance:
            disturbed.append(Disturbance(name, moved))
    return results, disturbed, len(start_poses) - len(handled)


def true_room(world: World, context: Context, name: str, task: Any, *, clearance: float = 0.005) -> bool:
    """Ground truth, for grading a "place" failure: whether the true target region had a
    spot for the object at all, given where everything truly is (its true size, the other
    objects' true footprints, `clearance` from them, the support's edge and the shelf's
    base). False means the scene was full, whatever the placement strategy.

    The spots tried: a 1 cm grid over the region, six yaws each (`layout.room_in_region`).
    """
    return room_in_region(world.scenario, world.shelf_pose(context), world.object_truths(context), name, task,
                          clearance=clearance)
