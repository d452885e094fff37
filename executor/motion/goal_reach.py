"""Whether a learned goal asks for the impossible: a target region beyond both arms.

A goal from another robot's data, or taught in another scenario's frame, can put hE's
location region where no arm of this robot reaches. Executing it would fail object by
object at the placement stage after minutes of simulation; this check says so at once.

It is a necessary condition only (the wrist above a spot in the region within the arm's
straight length of the shoulder), so it never refuses a region that some configuration
reaches; nearer regions that are still out of reach fail later, explained, at "place".
"""

import numpy as np

from executor.motion.scene import PlanningScene
from learning.goal import TaskGoal
from learning.model import PerceptModel

# Points per PCA axis of a location model's box that the check tries (its edges included).
GRID = 11


class UnreachableGoalError(ValueError):
    """hE's location region lies beyond the reach of every arm."""


def region_points(model: PerceptModel, *, grid: int = GRID) -> np.ndarray:
    """Points (k, 2) spread over a 2-D model's member region: mean + sum_i t_i tau_i e_i
    for t_i on a grid over [-1, 1]."""
    t = np.linspace(-1.0, 1.0, grid)
    T = np.stack(np.meshgrid(t, t), axis=-1).reshape(-1, 2)
    return model.mean_ + (T * model.tau_) @ model.components_


def check_goal_reachable(goal: TaskGoal, scene: PlanningScene) -> None:
    """Raise UnreachableGoalError when no spot of hE's `location` region, on the table or
    at the shelf's height, has a top-down wrist position within reach of any arm.

    Args:
        goal: the learned goal; only its `location` expectations are checked.
        scene: the robot's planning scene (shoulders, arm lengths, table and shelf).
    """
    scenario = scene.scenario
    arms = scenario.robot.arms
    heights = (scenario.table.top_z, scenario.table.top_z + scenario.shelf.height)
    for term in goal.expectations:
        if term.percept != "location" or term.model.mean_.shape != (2,):
            continue
        points = region_points(term.model)
        nearest = np.inf
        for arm in arms:
            for z in heights:
                wrist = np.column_stack([points, np.full(len(points), z + scene.tool_depth(arm))])
                gap = np.linalg.norm(wrist - scene.shoulder(arm)[None, :], axis=1) - scene.reach(arm)
                nearest = min(nearest, float(np.min(gap)))
        if nearest > 0:
            x, y = (float(v) for v in term.model.mean_)
            raise UnreachableGoalError(
                f"the goal's target region (hE location, centred at x={x:.2f} m, y={y:.2f} m in the robot frame) "
                f"is beyond the robot's reach: its nearest point is {nearest:.2f} m farther than either arm "
                "reaches. A goal learned in another frame or scenario needs its locations in this robot's "
                "frame (x forward, y left of the robot, metres); teach it again in this scenario"
            )
