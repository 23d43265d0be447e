"""StewartPlatformIk: desired top-plate pose -> six servo angles, by closed-form IK."""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, LeafSystem

from dwellcam.analysis.kinematics import StewartGeometry, inverse_kinematics


class StewartPlatformIk(LeafSystem):
    """Inverse kinematics of the Stewart platform as a system.

    Input ports:
      X_BP_desired: RigidTransform, pose of the top plate P in the base B (m).
    Output ports:
      servo_angles: (6,) rad, DESIGN.md's convention (from the horizontal, positive up).
      reachable: (1,) 1.0 when the present input is reachable, 0.0 when the output is the
        held last reachable command instead.

    An unreachable or non-finite request never reaches the servos: the output holds the last
    reachable command (home at start), which a periodic discrete update stores every `period`
    seconds. The upstream WorkspaceGuard should make this a rare backstop.
    """

    def __init__(self, *, geometry: StewartGeometry, period: float):
        super().__init__()
        self._geometry = geometry
        self._X_BP_desired = self.DeclareAbstractInputPort(
            "X_BP_desired", AbstractValue.Make(RigidTransform())
        )
        home = inverse_kinematics(geometry, *geometry.home_pose).angles
        self._held = self.DeclareDiscreteState(home)
        self._servo_angles = self.DeclareVectorOutputPort(
            "servo_angles", 6, self._calc_servo_angles
        )
        self.DeclareVectorOutputPort("reachable", 1, self._calc_reachable)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._store_reachable)

    def _solve(self, context) -> np.ndarray | None:
        X = self._X_BP_desired.Eval(context).GetAsMatrix4()
        ik = inverse_kinematics(self._geometry, X[:3, :3], X[:3, 3])
        return ik.angles if ik.reachable else None

    def _calc_servo_angles(self, context, output: BasicVector) -> None:
        angles = self._solve(context)
        if angles is None:
            angles = context.get_discrete_state(self._held).get_value()
        output.SetFromVector(angles)

    def _calc_reachable(self, context, output: BasicVector) -> None:
        output.SetAtIndex(0, 0.0 if self._solve(context) is None else 1.0)

    def _store_reachable(self, context, discrete_state) -> None:
        # The output is cached: IK runs once per step. It is the reachable solution or the
        # held command already, so storing it is always right.
        discrete_state.get_mutable_vector(self._held).SetFromVector(
            self._servo_angles.Eval(context)
        )
