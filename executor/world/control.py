"""The robot's joint commands: a leaf system whose trajectory can be replaced between runs."""

import dataclasses

import numpy as np
import numpy.typing as npt
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, Context, LeafSystem
from pydrake.trajectories import Trajectory

FloatArray = npt.NDArray[np.float64]


@dataclasses.dataclass
class _Command:
    """What a JointCommandSource outputs: a hold position, and optionally a trajectory."""

    q_hold: FloatArray
    trajectory: Trajectory | None = None
    derivative: Trajectory | None = None
    rows: npt.NDArray[np.int64] | None = None


class JointCommandSource(LeafSystem):
    """The desired state [q; v] of the robot's PD actuators, from a replaceable trajectory.

    The command vector has one entry per actuated joint in the order of `names` (for the
    humanoid: the left arm's 7 joints, its 2 fingers, then the same for the right arm). The
    trajectory lives in a context parameter, so it can be replaced between (or during) runs
    without rebuilding the diagram. Before its start time the trajectory's first value is
    held, after its end its last; without a trajectory the hold position is output with
    zero velocity.
    """

    def __init__(self, names: list[str], q_hold: npt.ArrayLike) -> None:
        super().__init__()
        self.names = list(names)
        q0 = np.asarray(q_hold, dtype=np.float64).copy()
        if q0.shape != (len(self.names),):
            raise ValueError(f"q_hold has shape {q0.shape}, expected ({len(self.names)},)")
        self._command_index = self.DeclareAbstractParameter(AbstractValue.Make(_Command(q_hold=q0)))
        self.DeclareVectorOutputPort("desired_state", 2 * len(self.names), self._calc_desired_state)

    def set_trajectory(self, context: Context, trajectory: Trajectory, *, rows: npt.ArrayLike | None = None) -> None:
        """Follow `trajectory` (times are simulation times).

        Args:
            context: the root (diagram) context.
            trajectory: a Drake trajectory (e.g. PiecewisePolynomial) with one row per
                commanded joint in `rows`.
            rows: indices into `names` that the trajectory's rows command (default: all);
                the other joints keep the current hold position.
        """
        rows_ = np.arange(len(self.names)) if rows is None else np.asarray(rows, dtype=np.int64)
        if trajectory.rows() != len(rows_) or trajectory.cols() != 1:
            raise ValueError(
                f"the trajectory has {trajectory.rows()} x {trajectory.cols()} values, expected {len(rows_)} x 1"
            )
        current = self._command(context)
        command = _Command(current.q_hold.copy(), trajectory, trajectory.MakeDerivative(), rows_)
        # The joints that the trajectory commands hold its last value once it ends.
        command.q_hold[rows_] = trajectory.value(trajectory.end_time()).ravel()
        self._set_command(context, command)

    def hold(self, context: Context, q: npt.ArrayLike) -> None:
        """Drop any trajectory and hold the positions `q` (one per name)."""
        q_ = np.asarray(q, dtype=np.float64).copy()
        if q_.shape != (len(self.names),):
            raise ValueError(f"q has shape {q_.shape}, expected ({len(self.names)},)")
        self._set_command(context, _Command(q_hold=q_))

    def desired_state(self, context: Context) -> FloatArray:
        """The current output [q; v] (root context)."""
        return self.get_output_port(0).Eval(self.GetMyContextFromRoot(context)).copy()

    def _command(self, root_context: Context) -> _Command:
        return self.GetMyContextFromRoot(root_context).get_abstract_parameter(self._command_index).get_value()

    def _set_command(self, root_context: Context, command: _Command) -> None:
        own = self.GetMyMutableContextFromRoot(root_context)
        own.get_mutable_abstract_parameter(self._command_index).set_value(command)

    def _calc_desired_state(self, context: Context, output: BasicVector) -> None:
        command: _Command = context.get_abstract_parameter(self._command_index).get_value()
        q = command.q_hold.copy()
        v = np.zeros_like(q)
        if command.trajectory is not None:
            traj = command.trajectory
            t = context.get_time()
            t_clamped = min(max(t, traj.start_time()), traj.end_time())
            q[command.rows] = traj.value(t_clamped).ravel()
            if traj.start_time() <= t <= traj.end_time():
                v[command.rows] = command.derivative.value(t).ravel()
        output.SetFromVector(np.concatenate([q, v]))
