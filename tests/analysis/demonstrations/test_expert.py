"""The scripted expert: plans, their timing, the hand's range, re-clutching, and what the
clutch + guard + servo-lag model makes of them (the Diagram test is in tests/diagrams)."""

import dataclasses

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from dwellcam.analysis.control.clutch import ClutchConfig
from dwellcam.analysis.control.guard import GuardConfig
from dwellcam.analysis.demonstrations.expert import (
    MINIMUM_JERK_PEAK_SPEED,
    ExpertConfig,
    ExpertPlan,
    centring_pans,
    minimum_jerk,
    plan_demonstration,
    predict_platform,
)
from dwellcam.analysis.learning.scoring import dwell_mask
from dwellcam.analysis.twin.scene import ForeignBody, PhantomScene
from dwellcam.analysis.twin.scene_generators import GeneratedScene, generate_scene

CLUTCH = ClutchConfig()
GUARD = GuardConfig()
CONFIG = ExpertConfig()
CASES = [(e, s) for e in (1, 2, 3) for s in range(4)]


def _plan(generated, seed, config=CONFIG):
    return plan_demonstration(generated, config=config, seed=seed, clutch=CLUTCH, guard=GUARD)


@pytest.fixture(scope="module")
def runs():
    out = {}
    for e, s in CASES:
        generated = generate_scene(e, s)
        plan = _plan(generated, s)
        out[e, s] = (generated, plan, predict_platform(plan.script, clutch=CLUTCH, guard=GUARD))
    return out


def _within(times, segment):
    return (times >= segment.t_start) & (times <= segment.t_end)


def test_minimum_jerk_profile():
    s = np.linspace(0, 1, 2001)
    p = minimum_jerk(s)
    assert p[0] == 0 and p[-1] == 1 and p[1000] == pytest.approx(0.5)
    v = np.gradient(p, s)
    assert v[0] == pytest.approx(0, abs=1e-5) and v[-1] == pytest.approx(0, abs=1e-5)
    assert v.max() == pytest.approx(MINIMUM_JERK_PEAK_SPEED, rel=1e-4)
    assert np.all(np.diff(p) >= 0)


def test_same_seed_same_plan_other_seed_other_plan():
    generated = generate_scene(2, 5)
    a, b, c = _plan(generated, 1), _plan(generated, 1), _plan(generated, 2)
    assert a.script == b.script and a.segments == b.segments
    assert a.script != c.script


def test_every_target_gets_one_dwell_of_at_least_k_and_glances_are_shorter(runs):
    glances = 0
    for (e, s), (generated, plan, _) in runs.items():
        dwells = plan.dwells
        assert sorted(d.body for d in dwells) == sorted(generated.targets), (e, s)
        assert all(d.duration >= CONFIG.min_dwell for d in dwells), (e, s)
        assert all(CONFIG.dwell_time[0] <= d.duration for d in dwells)
        for glance in plan.glances:
            assert glance.body in generated.distractors
            assert glance.duration < CONFIG.min_dwell
            glances += 1
        assert set(plan.tour) >= set(generated.targets)
        assert plan.duration == pytest.approx(plan.script.t[-1])
        # Every dwell and glance follows the reach to its body, after settling.
        reaches = {r.body: r for r in plan.of_kind("reach")}
        for hold in dwells + plan.glances:
            assert hold.t_start == pytest.approx(reaches[hold.body].t_end + CONFIG.settle_time)
    assert glances > 0  # some plans glance (probability 0.3 per distractor)


def test_the_platform_settles_on_each_target_and_only_dwells_pass_the_dwell_filter(runs):
    for (e, s), (_generated, plan, pred) in runs.items():
        assert not pred.limited.any(), (e, s)  # the guard never had to slow the plan
        speed = np.linalg.norm(np.diff(pred.commanded, axis=0), axis=1) / np.diff(pred.times)
        assert speed.max() < GUARD.max_speed * CONFIG.max_speed_fraction
        kept = dwell_mask(pred.times, -pred.measured, min_dwell=5.0, radius=2.0e-4)
        for dwell in plan.dwells:
            inside = _within(pred.times, dwell)
            error = np.linalg.norm(pred.measured[inside] - plan.pans[dwell.body], axis=1)
            assert error.max() < 1.0e-4, (e, s, dwell.body)  # tremor x scale, tens of microns
            assert kept[inside].all(), (e, s, dwell.body)
        for glance in plan.glances:
            assert not kept[_within(pred.times, glance)].any(), (e, s, glance.body)
        # Kept samples belong to dwells, give or take the last corrections before settling
        # (already within the stillness radius) and the slow first instants of the next
        # reach: nothing else (reaction, glance, re-clutch) is still for k.
        reaches = {r.body: r for r in plan.of_kind("reach")}
        near_dwell = np.zeros_like(kept)
        for dwell in plan.dwells:
            near_dwell |= (pred.times >= reaches[dwell.body].t_start) & (
                pred.times <= dwell.t_end + 0.5
            )
        assert not (kept & ~near_dwell).any(), (e, s)


def test_nothing_moves_before_the_reaction_delay(runs):
    for (e, s), (_, plan, pred) in runs.items():
        assert CONFIG.reaction_delay[0] <= plan.reaction_delay <= CONFIG.reaction_delay[1]
        t, pedal = np.asarray(plan.script.t), np.asarray(plan.script.pedal)
        first_press = t[np.argmax(pedal > 0.5)]
        assert np.abs(pred.commanded[pred.times < first_press]).max() < 1e-15, (e, s)
        # Between the press and the reaction delay only the tremor moves it.
        before = pred.times < plan.reaction_delay
        tremor = CLUTCH.scale * plan.tremor_amplitude * 2
        assert np.abs(pred.commanded[before]).max() <= tremor, (e, s)
        first_reach = plan.of_kind("reach")[0]
        assert first_reach.t_start >= plan.reaction_delay - 1e-9


def test_targets_are_visited_nearest_first(runs):
    for (e, s), (generated, plan, _) in runs.items():
        here = np.zeros(2)
        left = set(generated.targets)
        for name in [n for n in plan.tour if n in generated.targets]:
            distances = {t: np.linalg.norm(np.subtract(plan.pans[t], here)) for t in left}
            assert distances[name] == pytest.approx(min(distances.values())), (e, s)
            left.remove(name)
            here = np.asarray(plan.pans[name])


def test_reaches_over_and_undershoot_then_correct(runs):
    """Where the primary movement stops (the smoothed command first slows to a tenth of its
    peak speed), the platform is short of or past the goal; the reach then ends on it."""
    over = under = 0
    window = int(0.1 / (runs[1, 0][2].times[1] - runs[1, 0][2].times[0]))  # a tremor period
    for _, plan, pred in runs.values():
        start = np.zeros(2)
        for reach in plan.of_kind("reach"):
            goal = np.asarray(plan.pans[reach.body])
            length = np.linalg.norm(goal - start)
            inside = _within(pred.times, reach)
            kernel = np.ones(window) / window
            path = np.column_stack(
                [np.convolve(pred.commanded[inside, i], kernel, mode="same") for i in (0, 1)]
            )[window:-window]
            speed = np.linalg.norm(np.diff(path, axis=0), axis=1)
            peak = int(np.argmax(speed))
            stop = peak + int(np.argmax(speed[peak:] < 0.1 * speed[peak]))
            progress = (path[stop] - start) @ (goal - start) / length**2
            over += progress > 1.01
            under += progress < 0.99
            start = goal if reach.body in plan.targets else pred.commanded[inside][-1]
    assert over > 0 and under > 0


def test_the_hand_stays_in_its_comfortable_range_with_tremor(runs):
    half = np.asarray(CONFIG.comfortable_half_range)
    centre = np.asarray(CONFIG.hand_centre[:2])
    for (e, s), (_, plan, _) in runs.items():
        hand = np.column_stack([plan.script.x, plan.script.y]) - centre
        assert np.all(np.abs(hand) <= half), (e, s)
        assert CONFIG.tremor_amplitude[0] <= plan.tremor_amplitude <= CONFIG.tremor_amplitude[1]


def test_tremor_is_physiological_and_barely_moves_the_platform():
    # A dwell with the pedal held: the hand is still but for the tremor.
    config = dataclasses.replace(CONFIG, release_during_dwell=0.0, glance_probability=0.0)
    generated = generate_scene(1, 0)
    plan = _plan(generated, 3, config)
    dwell = plan.dwells[0]
    t = np.asarray(plan.script.t)
    inside = (t >= dwell.t_start) & (t <= dwell.t_end)
    assert np.all(np.asarray(plan.script.pedal)[inside] == 1.0)
    x = np.asarray(plan.script.x)[inside]
    x = x - x.mean()
    spectrum = np.abs(np.fft.rfft(x * np.hanning(len(x))))
    frequency = np.fft.rfftfreq(len(x), d=CONFIG.sample_period)[np.argmax(spectrum)]
    assert 7.5 <= frequency <= 12.5
    assert np.abs(x).max() == pytest.approx(plan.tremor_amplitude, rel=0.1)
    pred = predict_platform(plan.script, clutch=CLUTCH, guard=GUARD)
    jitter = pred.measured[_within(pred.times, dwell)] - plan.pans[dwell.body]
    assert 0 < np.linalg.norm(jitter, axis=1).max() < 2.0e-4  # below the dwell radius


def _far_scene() -> GeneratedScene:
    """One target 9 mm away: 45 mm of hand travel at scale 0.2."""
    scene = PhantomScene(bodies=[ForeignBody(name="far", position=[0.009, -0.004])]).validate()
    return GeneratedScene(scene=scene, targets=["far"], experiment=1, seed=0)


def test_reclutching_when_the_hand_would_leave_its_range():
    generated = _far_scene()
    tight = dataclasses.replace(CONFIG, comfortable_half_range=[0.012, 0.012], start_spread=0.0)
    for seed in range(5):
        plan = _plan(generated, seed, tight)
        assert len(plan.reclutches) >= 2, seed  # 45 mm of travel in a 24 mm box
        hand = np.column_stack([plan.script.x, plan.script.y])
        assert np.all(np.abs(hand) <= 0.012)
        pred = predict_platform(plan.script, clutch=CLUTCH, guard=GUARD)
        t, pedal = np.asarray(plan.script.t), np.asarray(plan.script.pedal)
        for r in plan.reclutches:
            assert np.all(pedal[(t > r.t_start + 1e-6) & (t < r.t_end - 1e-6)] == 0.0)
            held = pred.commanded[_within(pred.times, r)]
            assert np.ptp(held, axis=0).max() < 1e-12  # the platform holds while released
        dwell = plan.dwells[0]
        error = pred.measured[_within(pred.times, dwell)] - plan.pans["far"]
        assert np.linalg.norm(error, axis=1).max() < 1.0e-4
    roomy = dataclasses.replace(CONFIG, comfortable_half_range=[0.5, 0.5])
    assert all(not _plan(generated, seed, roomy).reclutches for seed in range(5))


def test_the_pan_that_centres_a_body_is_minus_its_position():
    generated = _far_scene()
    assert np.allclose(centring_pans(generated)["far"], [-0.009, 0.004])
    plan = _plan(generated, 0)
    # Scale 0.2 and 180 deg: the hand travels +x / 0.2 (engaged) to pan -x.
    hand = np.column_stack([plan.script.x, plan.script.y])
    pedal = np.asarray(plan.script.pedal) > 0.5
    engaged = np.diff(hand, axis=0)[pedal[1:] & pedal[:-1]].sum(axis=0)
    assert engaged == pytest.approx([0.045, -0.02], abs=2e-3)  # up to the tremor's share


def test_a_target_the_guard_cannot_centre_is_refused():
    scene = PhantomScene(bodies=[ForeignBody(name="edge", position=[0.0119, 0.0])]).validate()
    generated = GeneratedScene(scene=scene, targets=["edge"])
    with pytest.raises(ValueError, match="outside the guard's box"):
        _plan(generated, 0)
    with pytest.raises(ValueError, match="not bodies of the scene"):
        _plan(GeneratedScene(scene=scene, targets=["nope"]), 0)


def test_yaml_round_trips_and_validation():
    config = dataclasses.replace(CONFIG, glance_probability=0.5, dwell_time=[6.0, 7.0])
    assert yaml_load_typed(schema=ExpertConfig, data=yaml_dump_typed(config)) == config
    plan = _plan(generate_scene(3, 1), 4)
    assert yaml_load_typed(schema=ExpertPlan, data=yaml_dump_typed(plan)) == plan
    for field, value in [
        ("dwell_time", [4.0, 6.0]),  # below k
        ("max_still_time", 5.0),  # must stay below k
        ("glance_time", [1.0, 4.0]),  # + settle reaches max_still_time
        ("corrections", [0, 1]),  # a target needs an exact last correction
        ("visiting_order", "alphabetical"),
        ("reaction_delay", [0.5, 4.0]),  # the start would read as a dwell
        ("comfortable_half_range", [0.0002, 0.04]),
    ]:
        with pytest.raises(ValueError, match=field):
            dataclasses.replace(CONFIG, **{field: value}).validate()


def test_the_expert_centres_on_the_axis_of_the_lens_as_mounted():
    from dwellcam.analysis.camera.camera_model import EndoscopeCamera
    from dwellcam.analysis.camera.lens import LensMounting
    from dwellcam.analysis.platform.kinematics import StewartGeometry

    generated = _far_scene()
    mounting = LensMounting(roll_deg=20.0, tilt_deg=[1.0, 2.0], offset=[0.0008, -0.0005, 0.0])
    pan = centring_pans(generated, mounting=mounting)["far"]
    plane = generated.scene.plane_height_W_at_home(StewartGeometry.sprk())
    X_WC = mounting.X_WC(EndoscopeCamera().X_WC(plane))
    body = next(b for b in generated.scene.bodies if b.name == "far")
    centre = np.array([*(np.asarray(body.position)[:2] + pan), plane])
    ray = centre - X_WC[:3, 3]
    assert np.linalg.norm(np.cross(ray / np.linalg.norm(ray), X_WC[:3, 2])) < 1e-9  # on axis
    nominal = centring_pans(generated)["far"]
    assert np.linalg.norm(pan - nominal) > 0.002  # 0.9 mm offset + 50 mm x tan(2.2 deg)
