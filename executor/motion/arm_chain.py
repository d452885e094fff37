"""One arm's kinematic chain alone, for the first-stage IK of key poses.

A key pose constrains only the gripper frame G, which only the arm's 7 joints move; the
planning plant's InverseKinematics still carries every position of the robot, the shelf
and the held-object joints as decision variables (fixed by bounds) and computes the
kinematics of every body at each iterate. `ArmChain` copies the bodies and joints from
the world to G's body out of the planning plant into a plant of its own, so that the
same problem is solved over the 7 joints alone: about a third faster, and the same
solutions (to 1e-6 rad on 200 random poses against the planning plant's).
"""

import numpy as np
import numpy.typing as npt
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import (
    BodyIndex,
    FixedOffsetFrame,
    Frame,
    Joint,
    ModelInstanceIndex,
    RevoluteJoint,
    RigidBody,
    WeldJoint,
)

from executor.world.models import ARM_JOINTS

FloatArray = npt.NDArray[np.float64]


class ArmChain:
    """The bodies and joints between the world and `arm`'s tool frame, copied out of
    `plant` (finalised) into a kinematics-only plant.

    Attributes:
        plant: the chain's plant; its positions are the arm's 7 joints.
        context: a context of it for the IK.
        tool: the tool frame G in it.
        index: where each of the arm's joints (in `ARM_JOINTS` order) sits in its positions.
        lower, upper: the 7 joints' limits (in `ARM_JOINTS` order).
    """

    def __init__(self, plant: MultibodyPlant, robot: ModelInstanceIndex, arm: str) -> None:
        G = plant.GetFrameByName(f"{arm}_tool", robot)
        joints = _joints_to_world(plant, G.body().index())
        self.plant = MultibodyPlant(0.0)
        bodies = {plant.world_body().index(): self.plant.world_body()}
        for joint in reversed(joints):
            child = joint.child_body()
            bodies[child.index()] = self.plant.AddRigidBody(child.name(), child.default_spatial_inertia())
            F = self._copy_frame(joint.frame_on_parent(), bodies[joint.parent_body().index()])
            M = self._copy_frame(joint.frame_on_child(), bodies[child.index()])
            if isinstance(joint, RevoluteJoint):
                self.plant.AddJoint(RevoluteJoint(joint.name(), F, M, joint.revolute_axis(),
                                                  joint.position_lower_limit(), joint.position_upper_limit()))
            elif isinstance(joint, WeldJoint):
                self.plant.AddJoint(WeldJoint(joint.name(), F, M, joint.X_FM()))
            else:
                raise ValueError(f"the {arm} arm's joint {joint.name()!r} is a {joint.type_name()} joint; "
                                 "the arm chain copies revolute and weld joints only")
        self.tool = self._copy_frame(G, bodies[G.body().index()])
        self.plant.Finalize()
        if self.plant.num_positions() != len(ARM_JOINTS):
            raise ValueError(f"the {arm} arm's chain from the world to its tool frame has "
                             f"{self.plant.num_positions()} positions, expected {len(ARM_JOINTS)}")
        self.context = self.plant.CreateDefaultContext()
        self.index = np.array([self.plant.GetJointByName(f"{arm}_{j}").position_start() for j in ARM_JOINTS],
                              dtype=np.int64)
        self.lower = self.plant.GetPositionLowerLimits()[self.index]
        self.upper = self.plant.GetPositionUpperLimits()[self.index]

    def _copy_frame(self, frame: Frame, body: RigidBody) -> Frame:
        """`frame` (of the planning plant) on the chain's copy of its body."""
        if frame.index() == frame.body().body_frame().index():
            return body.body_frame()
        return self.plant.AddFrame(FixedOffsetFrame(frame.name(), body.body_frame(),
                                                    frame.GetFixedPoseInBodyFrame()))


def _joints_to_world(plant: MultibodyPlant, body_index: BodyIndex) -> list[Joint]:
    """The joints from the world to a body, the body's own first."""
    parent_joint = {plant.get_joint(j).child_body().index(): plant.get_joint(j) for j in plant.GetJointIndices()}
    joints = []
    while body_index != plant.world_body().index():
        joint = parent_joint[body_index]
        joints.append(joint)
        body_index = joint.parent_body().index()
    return joints
