"""CameraClutch: the paper's pedal-gated master-to-platform mapping (section V-B)."""

from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.framework import BasicVector, LeafSystem

from dwellcam.analysis.clutch import ClutchConfig, ClutchState, PackedClutch
from dwellcam.analysis.kinematics import StewartGeometry


class CameraClutch(LeafSystem):
    """Master pose + camera pedal -> desired top-plate pose, exactly as analysis/clutch.py.

    Input ports:
      X_MwM: RigidTransform, the master tip M in the master's world Mw (m).
      camera_pedal: (1,) 1.0 pressed, 0.0 released.
      valid: (1,) 1.0 when X_MwM is fresh and trustworthy; an invalid sample is a release.
    Output ports:
      X_BP_desired: RigidTransform, the commanded pose of the top plate P in the base B: home
        plus the scaled, projected clutch motion (before the WorkspaceGuard).
      engaged: (1,) 1.0 while the pedal is pressed and the master valid.

    Discrete state: analysis/clutch.py's PackedClutch vector (the ClutchState and the
    commanded offsets about home), updated every `period` s; outputs read the state, so a
    change at the inputs shows one period later, as on a real controller.
    """

    def __init__(self, *, config: ClutchConfig, geometry: StewartGeometry, period: float):
        super().__init__()
        self._clutch = PackedClutch(config)
        self._home = geometry.home_height
        self._X_MwM = self.DeclareAbstractInputPort("X_MwM", AbstractValue.Make(RigidTransform()))
        self._pedal = self.DeclareVectorInputPort("camera_pedal", 1)
        self._valid = self.DeclareVectorInputPort("valid", 1)
        self._state = self.DeclareDiscreteState(self._clutch.initial_vector())
        self.DeclareAbstractOutputPort(
            "X_BP_desired", lambda: AbstractValue.Make(RigidTransform()), self._calc_desired
        )
        self.DeclareVectorOutputPort("engaged", 1, self._calc_engaged)
        self.DeclarePeriodicDiscreteUpdateEvent(period, 0.0, self._update)

    def _update(self, context, discrete_state) -> None:
        new = self._clutch.step(
            context.get_discrete_state(self._state).get_value(),
            self._X_MwM.Eval(context).GetAsMatrix4(),
            pedal_pressed=self._pedal.Eval(context)[0] > 0.5,
            valid=self._valid.Eval(context)[0] > 0.5,
        )
        discrete_state.get_mutable_vector(self._state).SetFromVector(new)

    def _calc_desired(self, context, output) -> None:
        offsets = self._clutch.offsets(context.get_discrete_state(self._state).get_value())
        output.set_value(
            RigidTransform(RollPitchYaw(offsets[3:]), offsets[:3] + [0.0, 0.0, self._home])
        )

    def _calc_engaged(self, context, output: BasicVector) -> None:
        output.SetAtIndex(0, context.get_discrete_state(self._state).get_value()[1])

    def clutch_state(self, context) -> ClutchState:
        """The clutch's state in this system's context (for tests and logging)."""
        return self._clutch.state(context.get_discrete_state(self._state).get_value())
