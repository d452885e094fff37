"""Ground-truth test fixtures: task goals fitted directly from a task's true predicate.

Not learned: these stand in for taught goals where a test needs a goal quickly and
independently of teaching. hC is fitted on what perception sees of the objects that
qualify for the task, at points spread over the task's source region; hE on points drawn
inside the true target region (a margin from its edges), in the robot frame and in the
shelf's frame of each sampled shelf pose.
"""

import numpy as np

from executor.world.layout import sample_layout, sample_shelf_pose
from executor.world.camera import make_perceiver
from executor.world.tasks import qualifies, region, source_region, true_region
from executor.world.diagram import World
from learning.goal import CRITERION, EXPECTATION, GoalTerm, TaskGoal
from learning.model import PerceptModel
from perception.percepts import BASE_PERCEPTS

# How far inside the true region the fixture's expectation points lie (m).
TARGET_MARGIN = 0.05


def _region_points(area, rng: np.random.Generator, n: int, margin: float) -> np.ndarray:
    lo, hi = area.bounds()
    points = []
    while len(points) < n:
        P = rng.uniform(lo, hi, size=(4 * n, 2))
        points += list(P[np.asarray(area.signed_distance(P)) >= margin])
    return np.array(points[:n])


def _to_shelf(shelf, p_W: np.ndarray) -> np.ndarray:
    return shelf.to_shelf(p_W)


def ground_truth_goal_fixture(world: World, task: str, *, seed: int = 0, layouts: int = 3) -> TaskGoal:
    """A goal for `task` fitted from its true predicate (a ground-truth test fixture).

    Args:
        world: the world (perception runs on `layouts` seeded layouts of it).
        task: the task's name.
        seed: seeds the layouts and the sampled points.
        layouts: scenes perceived for the criteria's appearance percepts.
    """
    scenario = world.scenario
    spec = scenario.task(task)
    rng = np.random.default_rng(seed)
    context = world.create_context()
    appearance: dict[str, list[np.ndarray]] = {p: [] for p in ("width", "height", "corners", "area", "hue")}
    shelves = []
    for _ in range(layouts):
        layout = sample_layout(scenario, rng, task=task)
        world.apply_layout(context, layout)
        world.settle(world.make_simulator(context), max_time=0.5)
        perceiver = make_perceiver(world)
        state = perceiver.perceive(*world.render(context))
        poses = world.object_poses(context)
        for belief in state.beliefs:
            name = min(poses, key=lambda n: np.hypot(*(poses[n].translation()[:2] - belief.values["location"])))
            if qualifies(scenario.object(name), spec) and not belief.merged:
                for percept in appearance:
                    appearance[percept].append(belief.values[percept])
        shelves.append(layout.shelf)
    shelves += [sample_shelf_pose(scenario, rng) for _ in range(3)]
    start_W, start_S, end_W, end_S = [], [], [], []
    for shelf in shelves:
        source = source_region(spec, scenario, shelf)
        if spec.source == "table":
            # Anywhere on the table, away from the target region (the objects still to move).
            away = {"table_left": "table_right", "table_right": "table_left"}.get(spec.target, "table")
            source = region(away, scenario, shelf)
        points = _region_points(source, rng, 60, 0.04)
        start_W.append(points)
        start_S.append(_to_shelf(shelf, points))
        target = _region_points(true_region(spec, scenario, shelf), rng, 60, TARGET_MARGIN)
        end_W.append(target)
        end_S.append(_to_shelf(shelf, target))

    def model(percept: str, X) -> PerceptModel:
        return PerceptModel.for_percept(BASE_PERCEPTS[percept].eps).fit(np.asarray(X))

    criteria = [GoalTerm(p, CRITERION, model(p, v)) for p, v in appearance.items()]
    criteria += [
        GoalTerm("location", CRITERION, model("location", np.vstack(start_W))),
        GoalTerm("shelf_location", CRITERION, model("shelf_location", np.vstack(start_S))),
    ]
    expectations = [
        GoalTerm("location", EXPECTATION, model("location", np.vstack(end_W))),
        GoalTerm("shelf_location", EXPECTATION, model("shelf_location", np.vstack(end_S))),
    ]
    return TaskGoal(task, tuple(criteria), tuple(expectations), n_demonstrations=0, teachers=("ground-truth fixture",))

