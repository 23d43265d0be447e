"""The teleoperation Diagram: master -> camera clutch -> workspace guard -> platform (-> scene,
endoscope, Meshcat), wired from a `Scenario` (YAML, Drake's yaml_load_typed).

Alternatives are YAML-tagged union members, as in Drake's hardware_sim:
``mtm: !ScriptedMtm {script_file: motion.csv}`` or ``mtm: !MeshcatMtm {}``;
``platform: !SimulatedPlatform {}``. Every alternative has the same ports, so the rest of the
Diagram does not change when a simulated part is swapped for a hardware one.

Exported ports of the built Diagram (the "station"):
  X_MwM, camera_pedal, valid        the master source's outputs
  X_BP_desired, engaged             the clutch's outputs
  X_BP_commanded, limited           the guard's outputs (what the platform is sent)
  X_BP_measured, servo_angles_measured, servo_angles_commanded   the platform's outputs
"""

import dataclasses
import typing
from pathlib import Path

from pydrake.geometry import Meshcat
from pydrake.systems.framework import Diagram, DiagramBuilder

from dwellcam.analysis.clutch import ClutchConfig
from dwellcam.analysis.guard import GuardConfig
from dwellcam.analysis.kinematics import StewartGeometry
from dwellcam.analysis.mtm_script import MtmScript
from dwellcam.analysis.servo_model import ServoModelConfig
from dwellcam.systems import meshcat_mtm as meshcat_mtm_system
from dwellcam.systems import scripted_mtm as scripted_mtm_system
from dwellcam.systems.camera_clutch import CameraClutch
from dwellcam.systems.simulated_servos import SimulatedServos
from dwellcam.systems.stewart_forward_kinematics import StewartForwardKinematics
from dwellcam.systems.stewart_platform import StewartPlatformIk
from dwellcam.systems.workspace_guard import WorkspaceGuard

# ------------------------------------------------------------------ scenario dataclasses


@dataclasses.dataclass
class ScriptedMtm:
    """A master that plays a script: `script_file` (CSV or YAML, see analysis/mtm_script.py;
    relative to the scenario file, or package://dwellcam/...) or an inline `script`."""

    script_file: str = ""
    script: typing.Optional[MtmScript] = None  # noqa: UP045 (Drake's yaml needs Optional)


@dataclasses.dataclass
class MeshcatMtm(meshcat_mtm_system.MeshcatMtmConfig):
    """A virtual master driven from the Meshcat page (sliders, arrow keys, gamepad)."""


@dataclasses.dataclass
class SimulatedPlatform:
    """The SPRK in simulation: our IK, six simulated XL-320s, FK of their readings."""

    servos: ServoModelConfig = dataclasses.field(default_factory=ServoModelConfig)


MtmVariant = typing.Union[ScriptedMtm, MeshcatMtm]  # noqa: UP007 (Drake's yaml needs Union)
PlatformVariant = typing.Union[SimulatedPlatform]  # noqa: UP007


@dataclasses.dataclass
class Visualization:
    meshcat: bool = True
    """Show the rig in Meshcat (a URL is printed); off for batch runs."""
    publish_period: float = 1.0 / 30.0


@dataclasses.dataclass
class Scenario:
    """Everything a teleoperation run needs; see models/scenarios/*.yaml."""

    geometry_file: str = "package://dwellcam/sprk_geometry.yaml"
    mtm: MtmVariant = dataclasses.field(default_factory=ScriptedMtm)
    clutch: ClutchConfig = dataclasses.field(default_factory=ClutchConfig)
    guard: GuardConfig = dataclasses.field(default_factory=GuardConfig)
    platform: PlatformVariant = dataclasses.field(default_factory=SimulatedPlatform)
    visualization: Visualization = dataclasses.field(default_factory=Visualization)
    control_period: float = 0.005
    """s: the clutch, guard, IK and servo update period (200 Hz)."""
    duration: float = 10.0
    """s of simulated time; for hardware runs: until Ctrl-C."""
    realtime_rate: float = 0.0
    """Simulator target realtime rate; 0 runs as fast as possible."""


def resolve_path(text: str) -> Path:
    """A path from a scenario: package://dwellcam/... or a file path."""
    prefix = "package://dwellcam/"
    if text.startswith(prefix):
        from dwellcam.models import model_path

        return model_path(text[len(prefix) :])
    path = Path(text)
    if not path.exists():
        raise FileNotFoundError(f"scenario refers to '{text}', which does not exist ({path})")
    return path


def load_scenario(path: str | Path) -> Scenario:
    """Loads a scenario YAML file; relative paths inside it are relative to the file."""
    from pydrake.common.yaml import yaml_load_typed

    path = Path(path)
    try:
        scenario = yaml_load_typed(schema=Scenario, filename=str(path))
    except Exception as error:
        raise ValueError(f"{path}: not a valid teleop scenario: {error}") from error
    return _absolutise_paths(scenario, base_dir=path.parent)


def _absolutise_paths(scenario: Scenario, *, base_dir: Path) -> Scenario:
    """Makes the scenario's relative file references absolute (relative to base_dir)."""

    def fix(text: str) -> str:
        if not text or text.startswith("package://") or Path(text).is_absolute():
            return text
        return str((base_dir / text).resolve())

    scenario.geometry_file = fix(scenario.geometry_file)
    if isinstance(scenario.mtm, ScriptedMtm):
        scenario.mtm.script_file = fix(scenario.mtm.script_file)
    return scenario


# ----------------------------------------------------------------------------- builder


@dataclasses.dataclass
class TeleopStation:
    """The built Diagram and handles to its parts."""

    diagram: Diagram
    geometry: StewartGeometry
    mtm: object
    clutch: CameraClutch
    guard: WorkspaceGuard
    subsystems: dict


def _add_mtm(builder: DiagramBuilder, scenario: Scenario, meshcat: Meshcat | None):
    config = scenario.mtm
    if isinstance(config, ScriptedMtm):
        if config.script is not None:
            script = config.script
        elif config.script_file:
            script = MtmScript.load(resolve_path(config.script_file))
        else:
            raise ValueError("ScriptedMtm needs a script_file or an inline script")
        return builder.AddNamedSystem("mtm", scripted_mtm_system.ScriptedMtm(script=script))
    if isinstance(config, MeshcatMtm):
        if meshcat is None:
            raise ValueError("a MeshcatMtm needs Meshcat (visualization.meshcat: true)")
        return builder.AddNamedSystem(
            "mtm", meshcat_mtm_system.MeshcatMtm(meshcat=meshcat, config=config)
        )
    raise TypeError(f"unknown mtm variant {type(config).__name__}")


def _add_platform(builder: DiagramBuilder, scenario: Scenario, geometry: StewartGeometry) -> dict:
    """Adds the platform; returns {port name: output port or input port} of its interface:
    input X_BP_commanded; outputs X_BP_measured, servo_angles_measured, servo_angles_commanded."""
    config = scenario.platform
    period = scenario.control_period
    if isinstance(config, SimulatedPlatform):
        ik = builder.AddNamedSystem("ik", StewartPlatformIk(geometry=geometry, period=period))
        servos = builder.AddNamedSystem(
            "servos", SimulatedServos(geometry=geometry, config=config.servos, period=period)
        )
        fk = builder.AddNamedSystem(
            # FK runs when its output is read (logging, Meshcat); its warm start is refreshed
            # at 100 Hz at most, so a 1 kHz control loop does not pay for it every step.
            "fk",
            StewartForwardKinematics(geometry=geometry, period=max(period, 0.01)),
        )
        builder.Connect(
            ik.GetOutputPort("servo_angles"), servos.GetInputPort("servo_angles_commanded")
        )
        builder.Connect(
            servos.GetOutputPort("servo_angles_measured"), fk.GetInputPort("servo_angles")
        )
        return {
            "X_BP_commanded": ik.GetInputPort("X_BP_desired"),
            "X_BP_measured": fk.GetOutputPort("X_BP"),
            "servo_angles_measured": servos.GetOutputPort("servo_angles_measured"),
            "servo_angles_commanded": ik.GetOutputPort("servo_angles"),
        }
    raise TypeError(f"unknown platform variant {type(config).__name__}")


def build_teleop(
    scenario: Scenario, *, meshcat: Meshcat | None = None, builder: DiagramBuilder | None = None
) -> TeleopStation:
    """Wires the teleoperation Diagram of a scenario (see the module docstring for ports)."""
    geometry = StewartGeometry.load(resolve_path(scenario.geometry_file))
    builder = builder or DiagramBuilder()
    period = scenario.control_period
    mtm = _add_mtm(builder, scenario, meshcat)
    clutch = builder.AddNamedSystem(
        "clutch", CameraClutch(config=scenario.clutch, geometry=geometry, period=period)
    )
    guard = builder.AddNamedSystem(
        "guard", WorkspaceGuard(geometry=geometry, config=scenario.guard, period=period)
    )
    for name in ("X_MwM", "camera_pedal", "valid"):
        builder.Connect(mtm.GetOutputPort(name), clutch.GetInputPort(name))
    builder.Connect(clutch.GetOutputPort("X_BP_desired"), guard.GetInputPort("X_BP_desired"))
    platform = _add_platform(builder, scenario, geometry)
    builder.Connect(guard.GetOutputPort("X_BP_commanded"), platform["X_BP_commanded"])

    for name in ("X_MwM", "camera_pedal", "valid"):
        builder.ExportOutput(mtm.GetOutputPort(name), name)
    builder.ExportOutput(clutch.GetOutputPort("X_BP_desired"), "X_BP_desired")
    builder.ExportOutput(clutch.GetOutputPort("engaged"), "engaged")
    builder.ExportOutput(guard.GetOutputPort("X_BP_commanded"), "X_BP_commanded")
    builder.ExportOutput(guard.GetOutputPort("limited"), "limited")
    for name in ("X_BP_measured", "servo_angles_measured", "servo_angles_commanded"):
        builder.ExportOutput(platform[name], name)
    diagram = builder.Build()
    diagram.set_name("teleop")
    subsystems = {
        diagram.GetSubsystemByName(n).get_name(): diagram.GetSubsystemByName(n)
        for n in ("mtm", "clutch", "guard")
    }
    return TeleopStation(
        diagram=diagram,
        geometry=geometry,
        mtm=mtm,
        clutch=clutch,
        guard=guard,
        subsystems=subsystems,
    )
