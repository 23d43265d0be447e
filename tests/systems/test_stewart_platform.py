import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.systems.framework import DiagramBuilder

from dwellcam.analysis.kinematics import StewartGeometry, inverse_kinematics
from dwellcam.systems.stewart_forward_kinematics import StewartForwardKinematics
from dwellcam.systems.stewart_platform import StewartPlatformIk

SPRK = StewartGeometry.sprk().validate()
HOME = RigidTransform([0, 0, SPRK.home_height])


def pose(x=0.0, y=0.0, yaw=0.0):
    return RigidTransform(RollPitchYaw(0, 0, yaw), [x, y, SPRK.home_height])


def test_ik_system_outputs_ik_and_holds_unreachable_requests():
    system = StewartPlatformIk(geometry=SPRK, period=0.01)
    context = system.CreateDefaultContext()
    port = system.GetInputPort("X_BP_desired")
    angles = system.GetOutputPort("servo_angles")
    reachable = system.GetOutputPort("reachable")

    target = pose(0.005, -0.003, 0.05)
    port.FixValue(context, target)
    expected = inverse_kinematics(SPRK, target.rotation().matrix(), target.translation()).angles
    np.testing.assert_allclose(angles.Eval(context), expected)
    assert reachable.Eval(context)[0] == 1.0

    # Store it, then ask for something out of reach: the stored command is held.
    state = system.EvalUniquePeriodicDiscreteUpdate(context)
    context.SetDiscreteState(state.get_vector().get_value())
    port.FixValue(context, pose(0.05))
    np.testing.assert_allclose(angles.Eval(context), expected)
    assert reachable.Eval(context)[0] == 0.0
    nan = RigidTransform(pose(0.0))
    nan.set_translation([np.nan, 0, 0])
    port.FixValue(context, nan)
    np.testing.assert_allclose(angles.Eval(context), expected)
    assert np.isfinite(angles.Eval(context)).all()


def test_ik_system_starts_at_home():
    system = StewartPlatformIk(geometry=SPRK, period=0.01)
    context = system.CreateDefaultContext()
    system.GetInputPort("X_BP_desired").FixValue(context, pose(1.0))
    home = inverse_kinematics(SPRK, *SPRK.home_pose).angles
    np.testing.assert_allclose(system.GetOutputPort("servo_angles").Eval(context), home)


def test_fk_system_inverts_the_ik_system():
    builder = DiagramBuilder()
    ik = builder.AddSystem(StewartPlatformIk(geometry=SPRK, period=0.01))
    fk = builder.AddSystem(StewartForwardKinematics(geometry=SPRK, period=0.01))
    builder.Connect(ik.GetOutputPort("servo_angles"), fk.GetInputPort("servo_angles"))
    builder.ExportInput(ik.GetInputPort("X_BP_desired"), "X_BP_desired")
    builder.ExportOutput(fk.GetOutputPort("X_BP"), "X_BP")
    builder.ExportOutput(fk.GetOutputPort("fk_ok"), "fk_ok")
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    target = pose(-0.008, 0.006, -0.1)
    diagram.GetInputPort("X_BP_desired").FixValue(context, target)
    X = diagram.GetOutputPort("X_BP").Eval(context)
    assert X.IsNearlyEqualTo(target, 1e-9)
    assert diagram.GetOutputPort("fk_ok").Eval(context)[0] == 1.0


def test_fk_system_holds_the_last_good_pose_on_impossible_angles():
    fk = StewartForwardKinematics(geometry=SPRK, period=0.01)
    context = fk.CreateDefaultContext()
    fk.GetInputPort("servo_angles").FixValue(context, np.radians([90, -90, 90, -90, 90, -90]))
    assert fk.GetOutputPort("fk_ok").Eval(context)[0] == 0.0
    assert fk.GetOutputPort("X_BP").Eval(context).IsNearlyEqualTo(HOME, 1e-12)
