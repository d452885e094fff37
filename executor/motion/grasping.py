"""Grasps from what perception saw: a top-down antipodal grasp across the blob's minor axis.

Perception gives each belief the best-fitting ellipse of its footprint (`width`, `height`
along the major axis at `axis_angle`), the footprint's polygon area, and the height of its
top above the table from depth (`top_height`). From these, `estimate_object` makes the
object's box for planning and its likely width:

- an ellipse fitted to a rectangle has axes 2/sqrt(3) times its sides, to a disc the
  diameter; the area and axis ratio give the rectangle's sides, sqrt(A r) and sqrt(A / r).
  A round blob with a many-cornered outline is a disc, whose diameter is the ellipse's
  axis. The grasp uses the smaller estimate of the width (a grip a little too tight only
  squeezes harder, up to the fingers' force limit); obstacles and footprints use the
  estimated sides plus a small margin.
- the support (table or shelf top) is where the footprint's centre lies on the perceived
  shelf; the object's height is its top above that support.

`grasp_candidates` lists grasps best first: across the minor axis at the widest opening
the hand allows, then a narrower opening (for crowded spots), then off-centre along a long
object's major axis (when the palm would meet a fixture or neighbour at its centre), then
across the major axis when the object is short enough. The gripper frame G sits at the object's mid-height, but
keeps the pads' lower edges clear of the support.
"""

import dataclasses
import math

import numpy as np
import numpy.typing as npt
from pydrake.math import RigidTransform, RotationMatrix

from executor.motion.collision import HeldObject, Obstacle
from executor.motion.ik import top_down_pose
from executor.world.footprints import Footprint
from executor.world.scenario import Scenario
from perception.state import Belief

FloatArray = npt.NDArray[np.float64]

# Half the height of a finger pad (m): G is at the pads' centre.
PAD_HALF_HEIGHT = 0.0125
# Widest opening of the parallel-jaw gripper (m): two fingers of 0 to 5 cm each.
MAX_OPENING = 0.10
# The fingers (models/humanoid/humanoid.sdf): 2.2 cm deep along x_G; each one's outer face
# 1.6 cm beyond its inner face, which is at half the opening from G.
FINGER_DEPTH = 0.022
FINGER_OUTER = 0.016
# A footprint this round (minor / major axis) whose simplified outline has at least this
# many corners is a disc; a rectangle's outline has four.
DISC_RATIO = 0.9
DISC_CORNERS = 6


class GraspError(ValueError):
    """A belief that cannot be grasped (no footprint, or wider than the hand opens)."""


@dataclasses.dataclass(frozen=True)
class GraspParams:
    """How grasps are made from percepts.

    Attributes:
        clearance: gap (m) between each open finger and the object's side before closing.
        narrow_clearance: the same for the narrow fallback grasp (crowded spots, and the
            book, 8.5 cm wide in a hand that opens 10 cm); perception errs by about 1 mm.
        release_clearance: the gap each finger opens to when letting go (m): enough to
            free the object, small enough to miss its neighbours.
        squeeze: how far (m) inside the estimated width each finger is commanded when
            closed, so that it presses with about stiffness * squeeze, up to its force limit.
        pad_clearance: least height (m) of the pads' lower edges above the support.
        approach_height: height (m) of the pre-grasp and pre-place poses above the grasp
            and place poses.
        lift_height: how high (m) the object is lifted before transit.
        release_height: height (m) above its resting pose at which the object is let go.
        default_height: object height (m) assumed when the belief has no depth.
        extent_margin: added to each side of the estimated footprint (m) for obstacles and
            placement, covering the estimate's error.
        max_offset: how far (m) a long object may be grasped from its centre along its
            major axis, when a centred grasp does not fit.
        pad_inset: in such a grasp, how far (m) the finger pads stay inside the object's
            ends (a tea bag, 7.5 cm long, may be taken 1.85 cm off its centre: away from the
            shelf beside it, say).
    """

    clearance: float = 0.015
    narrow_clearance: float = 0.005
    release_clearance: float = 0.005
    squeeze: float = 0.005
    pad_clearance: float = 0.006
    approach_height: float = 0.08
    lift_height: float = 0.10
    release_height: float = 0.004
    default_height: float = 0.02
    extent_margin: float = 0.0015
    max_offset: float = 0.035
    pad_inset: float = 0.008


@dataclasses.dataclass(frozen=True)
class ObjectEstimate:
    """One perceived object, as manipulation sees it.

    Attributes:
        belief_id: the belief it was made from.
        p_W: (x, y) of the footprint's centre in W (m).
        yaw: angle of the footprint's major axis about z_W (rad).
        length, width: the footprint's extent along and across the major axis (m): the
            estimated sides plus a margin, for obstacles and placement.
        grip_width: the estimated width across the minor axis (m), for the fingers.
        grip_length: the estimated length along the major axis (m).
        height: height of its top above its support (m).
        support: "table" or "shelf".
        support_z: height of the support's surface in W (m).
    """

    belief_id: str
    p_W: tuple[float, float]
    yaw: float
    length: float
    width: float
    grip_width: float
    grip_length: float
    height: float
    support: str
    support_z: float

    def footprint(self) -> Footprint:
        """The footprint on the support (a rectangle of the estimated extent)."""
        return Footprint(self.p_W[0], self.p_W[1], self.length, self.width, self.yaw)

    def obstacle(self) -> Obstacle:
        """The object as a box standing on its support."""
        return Obstacle(
            self.belief_id,
            (self.p_W[0], self.p_W[1], self.support_z + 0.5 * self.height),
            (self.length, self.width, self.height),
            self.yaw,
        )


def estimate_object(
    belief: Belief,
    scenario: Scenario,
    shelf: tuple[float, float, float] | None,
    *,
    params: GraspParams = GraspParams(),
) -> ObjectEstimate:
    """The object a belief shows, for grasping and planning.

    Args:
        belief: a perceived belief with width, height, area and location (and, ideally,
            axis_angle and top_height).
        scenario: the world (the table's and shelf's heights and the shelf's size).
        shelf: the perceived shelf pose (x, y, yaw), or None when not seen.
        params: grasp parameters (the height assumed without depth).

    Raises:
        GraspError: the belief lacks a percept that grasping needs.
    """
    missing = [p for p in ("width", "height", "area", "location") if p not in belief.values]
    if missing:
        raise GraspError(f"belief {belief.id} has no {', '.join(missing)} percept: perception must compute them")
    width = float(belief.values["width"][0])
    length = float(belief.values["height"][0])
    area = float(belief.values["area"][0])
    if not (width > 0 and length > 0 and area > 0):
        raise GraspError(f"belief {belief.id} has a degenerate footprint (width {width}, height {length}, area {area})")
    ratio = width / length
    corners = float(belief.values["corners"][0]) if "corners" in belief.values else 4.0
    if ratio >= DISC_RATIO and corners >= DISC_CORNERS:
        # A round footprint (an upright cylinder): the ellipse's axes are its diameter.
        grip_width = grip_length = width
    else:
        grip_width = min(width, math.sqrt(area * ratio))
        grip_length = min(length, math.sqrt(area / ratio))
    x, y = (float(v) for v in belief.values["location"])
    on_shelf = shelf is not None and Footprint(shelf[0], shelf[1], *scenario.shelf.size, shelf[2]).contains_points(
        [[x, y]]
    )[0]
    support_height = scenario.shelf.height if on_shelf else 0.0
    if belief.top_height is not None and belief.top_height - support_height > 0.003:
        height = float(belief.top_height - support_height)
    else:
        height = params.default_height
    return ObjectEstimate(
        belief_id=belief.id,
        p_W=(x, y),
        yaw=float(belief.axis_angle) if belief.axis_angle is not None else 0.0,
        length=grip_length + 2 * params.extent_margin,
        width=grip_width + 2 * params.extent_margin,
        grip_width=grip_width,
        grip_length=grip_length,
        height=height,
        support="shelf" if on_shelf else "table",
        support_z=scenario.table.top_z + support_height,
    )


@dataclasses.dataclass(frozen=True)
class Grasp:
    """A top-down grasp of an estimated object.

    Attributes:
        yaw: angle of x_G about z_W (`top_down_pose`); the fingers close across it.
        X_WG: the gripper pose at the grasp.
        opening: the fingers' opening (m, both together) while approaching.
        closed: the opening commanded when closed (inside the object: the squeeze).
        across: the object's estimated extent between the fingers (m).
        X_GO: the object's box frame in G at the grasp (for the held object and the place).
        object_size: the box's size (length, width, height), m.
    """

    yaw: float
    X_WG: RigidTransform
    opening: float
    closed: float
    across: float
    X_GO: RigidTransform
    object_size: tuple[float, float, float]

    def held(self, *, shrink: float) -> HeldObject:
        """The object in the hand for planning, each face moved in by `shrink` (m) so that
        it does not touch the support it is lifted from or lowered onto."""
        size = tuple(max(s - 2 * shrink, 0.004) for s in self.object_size)
        return HeldObject(size, self.X_GO)  # type: ignore[arg-type]

    def hand_footprint(self, opening: float) -> tuple[float, float, float, float, float]:
        """The fingers' outline on the table plane, opened to `opening`, in the object's
        box frame: (x, y, length, width, yaw) of the rectangle that holds both fingers.
        Placing beside a neighbour, the fingers need room on two sides only."""
        X_OG = self.X_GO.inverse()
        p = X_OG.translation()
        yaw = float(np.arctan2(X_OG.rotation().matrix()[1, 0], X_OG.rotation().matrix()[0, 0]))
        return (float(p[0]), float(p[1]), FINGER_DEPTH, opening + 2 * FINGER_OUTER, yaw)

    def pregrasp(self, params: GraspParams) -> RigidTransform:
        return RigidTransform(self.X_WG.rotation(), self.X_WG.translation() + [0.0, 0.0, params.approach_height])

    def lifted(self, params: GraspParams) -> RigidTransform:
        return RigidTransform(self.X_WG.rotation(), self.X_WG.translation() + [0.0, 0.0, params.lift_height])


def grasp_height(estimate: ObjectEstimate, params: GraspParams) -> float:
    """Height of G above the support: the object's mid-height, the pads kept clear of the support."""
    return max(0.5 * estimate.height, PAD_HALF_HEIGHT + params.pad_clearance)


def grasp_candidates(estimate: ObjectEstimate, params: GraspParams = GraspParams()) -> list[Grasp]:
    """Grasps of an object, best first.

    Raises:
        GraspError: the object is wider than the hand opens, whichever way it is turned.
    """
    z_G = estimate.support_z + grasp_height(estimate, params)
    # The finger pads are 2.2 cm deep along x_G: an off-centre grasp keeps them on the object.
    reach = max(0.0, min(params.max_offset, 0.5 * estimate.grip_length - 0.5 * FINGER_DEPTH - params.pad_inset))
    offsets = (0.0, -reach, reach) if reach > 0.01 else (0.0,)
    options = []
    # Across the minor axis (x_G along the major axis), wide then narrow, centred then off
    # centre; then across the major axis, when it fits.
    for turn, across in ((0.0, estimate.grip_width), (math.pi / 2, estimate.grip_length)):
        for offset in offsets if turn == 0.0 else (0.0,):
            for clearance in (params.clearance, params.narrow_clearance):
                opening = across + 2 * clearance
                if opening > MAX_OPENING:
                    opening = MAX_OPENING
                    if opening - across < 2 * params.narrow_clearance - 1e-9:
                        continue
                if any(abs(o[1] - opening) < 1e-4 and o[0] == turn and o[3] == offset for o in options):
                    continue
                options.append((turn, opening, across, offset))
    if not options:
        raise GraspError(
            f"belief {estimate.belief_id} is {estimate.grip_width * 100:.1f} cm wide across its minor axis; "
            f"the hand opens {MAX_OPENING * 100:.0f} cm"
        )
    grasps = []
    axis = np.array([math.cos(estimate.yaw), math.sin(estimate.yaw)])
    for turn, opening, across, offset in options:
        yaw = estimate.yaw + turn
        p_xy = np.asarray(estimate.p_W) + offset * axis
        X_WG = top_down_pose([p_xy[0], p_xy[1], z_G], yaw)
        # The object's box frame B: centred on its footprint at mid-height, x along its
        # major axis.
        X_WB = RigidTransform(
            RotationMatrix.MakeZRotation(estimate.yaw),
            [estimate.p_W[0], estimate.p_W[1], estimate.support_z + 0.5 * estimate.height],
        )
        grasps.append(
            Grasp(
                yaw=yaw,
                X_WG=X_WG,
                opening=opening,
                closed=max(across - 2 * params.squeeze, 0.0),
                across=across,
                X_GO=X_WG.inverse() @ X_WB,
                object_size=(estimate.length, estimate.width, estimate.height),
            )
        )
    return grasps


def place_pose(grasp: Grasp, p_W: npt.ArrayLike, support_z: float, turn: float, params: GraspParams) -> RigidTransform:
    """The gripper pose that sets the grasped object down with its footprint centre at
    `p_W` (x, y) on a support at `support_z`, turned by `turn` (rad) about z_W, released
    `params.release_height` above it."""
    R_WG = RotationMatrix.MakeZRotation(turn) @ grasp.X_WG.rotation()
    # Where G must be so that the object's box centre lands at the target.
    p_GO_W = R_WG @ grasp.X_GO.translation()
    half_height = 0.5 * grasp.object_size[2]
    p_WO = np.array([p_W[0], p_W[1], support_z + half_height + params.release_height])
    return RigidTransform(R_WG, p_WO - p_GO_W)
