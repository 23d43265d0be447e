"""WorkspaceGuard: keeps every platform command in the certified workspace, under speed limits."""

from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.framework import LeafSystem

from dwellcam.analysis.guard import GuardConfig, WorkspaceGuardLogic
from dwellcam.analysis.kinematics import StewartGeometry, offsets_from_pose


class WorkspaceGuard(LeafSystem):
    """Desired top-plate pose -> safe commanded pose (analysis/guard.py).

    Input ports:
      X_BP_desired: RigidTransform, requested pose of P in B.
    Output ports:
      X_BP_commanded: RigidTransform, inside the certified box and speed limits, always.
      limited: (1,) 1.0 when the last request was altered (outside the box, too fast, or
        non-finite), 0.0 when it passed unchanged.

    Construction certifies the configured box (`certify_box`) and raises
    UncertifiedWorkspaceError if it cannot. Discrete state: the safe offsets about home (6)
    and the limited flag (1), updated every `period` s; it starts at home.
    """

    def __init__(self, *, geometry: StewartGeometry, config: GuardConfig, period: float):
        super().__init__()
        self._logic = WorkspaceGuardLogic(geometry=geometry, config=config)
        self._geometry = geometry
        self._period = period
        self._desired = self.DeclareAbstractInputPort(
            "X_BP_desired", AbstractValue.Make(RigidTransform())
        )
        self._offsets = self.DeclareDiscreteState(6)
        self._limited = self.DeclareDiscreteState(1)
        self.DeclareAbstractOutputPort(
            "X_BP_commanded", lambda: AbstractValue.Make(RigidTransform()), self._calc_commanded
        )
        self.DeclareStateOutputPort("limited", self._limited)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    @property
    def logic(self) -> WorkspaceGuardLogic:
        return self._logic

    def _update(self, context, discrete_state) -> None:
        X = self._desired.Eval(context)
        request = offsets_from_pose(self._geometry, X.rotation().matrix(), X.translation())
        previous = context.get_discrete_state(self._offsets).get_value()
        safe, limited = self._logic.step(request, previous, self._period)
        discrete_state.get_mutable_vector(self._offsets).SetFromVector(safe)
        discrete_state.get_mutable_vector(self._limited).SetAtIndex(0, float(limited))

    def _calc_commanded(self, context, output) -> None:
        offsets = context.get_discrete_state(self._offsets).get_value()
        output.set_value(
            RigidTransform(
                RollPitchYaw(offsets[3:]), offsets[:3] + [0.0, 0.0, self._geometry.home_height]
            )
        )
