"""The realistic-scenario parts of the simulation: multi-segment motions, PID and per-run
controllers, plant mismatch, joint stops, faults outside the catalogue and the scenario splits."""

import dataclasses
import math
import warnings

import pytest
import torch

from fdi import datasets, robots, sim
from fdi.errors import ConfigError
from fdi.datasets.splits import plain
from tests.datasets.test_splits import compose
from tests.tolerances import ROUNDING


def test_segments_rest_to_rest_through_the_waypoints():
    w = torch.tensor([[[0.0, 1.0], [1.0, 0.5], [0.2, 0.5]]], dtype=torch.float64)
    begin, duration = torch.tensor([[0.3, 1.5]], dtype=torch.float64), torch.tensor([[1.0, 0.8]], dtype=torch.float64)
    for profile, peak in (("quintic", 1.875), ("trapezoid", 1 / 0.75)):
        ref = sim.Segments(w, begin, duration, profile=profile)
        for t, point in ((0.0, 0), (0.3, 0), (1.3, 1), (1.4, 1), (2.3, 2), (3.0, 2)):   # at rest at waypoints
            q, qd, qdd = ref(t)
            assert torch.allclose(q, w[:, point], atol=1e-12) and qd.abs().max() < 1e-12, (profile, t)
            # the trapezoid's acceleration steps at a segment's ends: either side is right there
            assert qdd.abs().max() < 1e-12 or t in (0.3, 1.3, 2.3), (profile, t)
        ts = torch.linspace(0.0, 3.0, 3001, dtype=torch.float64)
        q, qd, qdd = (torch.stack(x, 1) for x in zip(*(ref(float(t)) for t in ts)))
        # q̇_r and q̈_r are the derivatives of q_r (central differences, h = 1 ms: errors h²·max|q⁽³⁾|/6
        # <= 2e-5 and h²·max|q⁽⁴⁾|/6 <= 1.2e-4 for the quintic), away from where the jerk or the
        # acceleration steps
        h = 1e-3
        kinks = [0.3, 1.3, 1.5, 2.3] + ([0.55, 1.05, 1.7, 2.1] if profile == "trapezoid" else [])
        steady = torch.stack([(ts[1:-1] - k).abs() > 2.5 * h for k in kinks]).all(0)
        for x, dx, tol in ((q, qd, 2e-5), (qd, qdd, 1.2e-4)):
            assert torch.allclose(((x[:, 2:] - x[:, :-2]) / (2 * h))[:, steady], dx[:, 1:-1][:, steady], atol=tol)
        assert qd[0, :, 0].abs().max().item() == pytest.approx(peak * 1.0 / 1.0, rel=1e-6)
    with pytest.raises(ValueError, match="begin: a segment begins before the previous one ends"):
        sim.Segments(w, torch.tensor([[0.3, 1.0]], dtype=torch.float64), duration)


def test_pid_and_per_run_controllers():
    arm = robots.load("twolink")
    q = torch.tensor([[0.3, 0.2], [1.0, -0.4], [0.5, 0.5]], dtype=torch.float64)
    error = torch.tensor([0.01, -0.02], dtype=torch.float64)
    zero = torch.zeros_like(q)
    pid = sim.PID(arm, kp=[50.0, 5.0], kd=[10.0, 1.0], ki=[100.0, 10.0])
    pid.begin(3, 0.01)
    for k in range(1, 4):   # held still with a constant error: τ = g + kp·e + ki·k·e·dt
        tau, _ = pid(q, zero, q + error, zero, zero)
        expected = arm.gravity(q) + torch.tensor([50.0, 5.0]) * error + torch.tensor([100.0, 10.0]) * k * error * 0.01
        assert torch.allclose(tau, expected, atol=1e-12)
    ct = sim.ComputedTorque(arm, 64.0, 16.0)
    per = sim.PerRun([ct, sim.PID(arm, kp=50.0, kd=10.0)], [1, 0, 1])
    per.begin(3, 0.01)
    qd_ref = torch.full_like(q, 0.1)
    tau, _ = per(q, zero, q + error, qd_ref, zero)
    assert torch.allclose(tau[1], ct(q[1:2], zero[1:2], q[1:2] + error, qd_ref[1:2], zero[1:2])[0][0], atol=1e-12)
    pd_g = arm.gravity(q[[0, 2]]) + arm.friction(qd_ref[[0, 2]]) + 50 * error + 10 * qd_ref[[0, 2]]
    assert torch.allclose(tau[[0, 2]], pd_g, atol=1e-12)


@pytest.mark.parametrize("coulomb_velocity", [0.0, 0.05])
def test_mismatched_plant_is_each_runs_own_robot(coulomb_velocity):
    arm = robots.load("puma560")
    g = torch.Generator().manual_seed(1)
    B = 3
    q, _ = sim.random_motions(arm, B, g, 0.3)
    qd = torch.randn(B, 6, generator=g, dtype=torch.float64)
    tau = 10 * torch.randn(B, 6, generator=g, dtype=torch.float64)
    payload, friction = torch.tensor([0.8, 1.0, 1.2], dtype=torch.float64), 0.7 + 0.6 * torch.rand(B, 6, generator=g,
                                                                                                    dtype=torch.float64)
    for link in (5, 2):
        plant = sim.Plant(arm, coulomb_velocity, sim.Mismatch(payload, friction, link=link))
        locked = torch.tensor([[False] * 6, [True] + [False] * 5, [False, False, True, False, False, True]])
        for mask in (None, locked):
            got = plant.acceleration(q, qd, tau, mask)
            for b in range(B):
                body = torch.arange(6) == link
                scale = torch.where(body, payload[b], 1.0).double()
                own = arm.with_parameters(mass=arm.mass * scale, inertia=arm.inertia * scale[:, None, None],
                                          viscous=arm.viscous * friction[b], coulomb=arm.coulomb * friction[b][:, None])
                expected = sim.Plant(own, coulomb_velocity).acceleration(q[b:b + 1], qd[b:b + 1], tau[b:b + 1],
                                                                         None if mask is None else mask[b:b + 1])
                assert torch.allclose(got[b], expected[0], rtol=1e-10, atol=1e-10), (link, b)
            rows = torch.tensor([2, 0])
            own0 = arm.with_parameters(mass=arm.mass * torch.where(torch.arange(6) == link, payload[0], 1.0).double(),
                                       inertia=arm.inertia * torch.where(torch.arange(6) == link, payload[0],
                                                                         1.0).double()[:, None, None])
            assert torch.allclose(plant.mass_matrix(q[rows], rows)[1], own0.mass_matrix(q[0]), atol=1e-12)


def test_joint_stops_catch_a_falling_link():
    arm = robots.load("twolink")
    ref = sim.Quintic(arm.poses["start"][None], arm.poses["end"][None], 2.0)
    fault = [sim.FreeSwinging(1, start=5)]
    with pytest.raises(sim.SimulationError, match="beyond the joint limits"):
        sim.simulate(arm, ref, 150, 0.01, faults=fault)
    runs = sim.simulate(arm, ref, 150, 0.01, faults=fault, joint_stops=True)
    lo, hi = arm.joint_limits[1].tolist()
    at_stop = (runs.q_true[0, :, 1] - lo).abs().lt(1e-12) | (runs.q_true[0, :, 1] - hi).abs().lt(1e-12)
    assert at_stop.any() and torch.all(runs.q_true[0, :, 1] >= lo) and torch.all(runs.q_true[0, :, 1] <= hi)
    arrived = int(at_stop.int().argmax())
    assert runs.qd_true[0, arrived, 1] == 0


def scenario(split="scenario_test", seed=0, **overrides):
    spec = {"trajectories": 2, "samples": 150, "onset": "[20,100]",
            "motion": "{segments: 2, duration: [0.3, 0.5], hold: [0.05, 0.15], max_displacement: 1.0, "
                      "min_displacement: 0.3}", **overrides}
    cfg = compose("twolink", *(f"robot.data.{split}.{k}={v}" for k, v in spec.items()))
    with warnings.catch_warnings():  # locked and free-swinging joints drive the controller to its limits
        warnings.filterwarnings("ignore", message="simulate: .* commanded torques saturated")
        return datasets.make_split(cfg, split, seed=seed)


@pytest.fixture(scope="module")
def scenario_runs():
    return scenario()


def test_scenario_split_whole_runs_and_faults_outside_the_catalogue(scenario_runs):
    runs = scenario_runs
    cfg = compose("twolink").data.scenario_test
    C = len(cfg.conditions)
    assert runs.q.shape == (2 * C, 151, 2) and runs.n_catalogue == 2 and len(runs.fault_names) == C
    assert runs.fault_names[:3] == ("none", "locked_joint0", "locked_joint1")
    assert runs.fault_names[3:] == ("free_swinging_joint0", "free_swinging_joint1", "loss_of_effectiveness0.3_joint0",
                                    "loss_of_effectiveness0.7_joint1", "torque_bias+3_joint0", "torque_bias-3_joint1")
    assert runs.fault_class.tolist() == [k for k in range(C) for _ in range(2)]
    assert torch.all(runs.time_offset == 0)                             # whole runs, no windows
    # rest at both ends of the reference, and in between (the holds)
    still = (runs.q_ref[:, 1:] - runs.q_ref[:, :-1]).abs().amax(-1) == 0
    assert still[:, :5].all() and still[:, -5:].all() and (still[:, 10:-10].any(1)).all()
    assert (~still).any(1).all()
    # per trajectory the same plant and controller under every condition: equal until the onset (to
    # rounding: the runs sit at other places in one batch)
    onset = runs.onset
    for b in range(2, 2 * C):
        torch.testing.assert_close(runs.q_true[b, :onset[b] + 1], runs.q_true[b % 2, :onset[b] + 1],
                                   rtol=0, atol=ROUNDING)
    assert torch.all(runs.fault_effect[:2] == 0) and torch.all(runs.fault_effect[2:] > 0)
    assert torch.equal(runs.changes_motion(), runs.fault_effect > sim.MOTION_CHANGE)
    assert torch.equal(runs.changes_motion(math.inf), torch.zeros(2 * C, dtype=torch.bool))
    settings = runs.settings
    assert settings["noise"] == {"q": [0.0] * 2, "qd": [0.0] * 2}   # the encoder's counts, a derived velocity
    sensors = settings["sensors"]
    assert sensors["velocity"] == cfg.sensors.velocity == "lowpass"
    assert sensors["resolution"] == [cfg.sensors.resolution] * 2 and sensors["dropout"] == cfg.sensors.dropout
    scale = torch.tensor(sensors["torque_scale"])   # drawn per trajectory and joint, shared by its conditions
    assert torch.equal(scale, scale[:2].repeat(C, 1)) and not torch.equal(scale[0], scale[1])
    assert bool(((scale >= cfg.sensors.torque_scale[0]) & (scale <= cfg.sensors.torque_scale[1])).all())
    assert settings["controller"]["type"] == "per_run" and settings["mismatch"]["payload"]
    assert settings["joint_stops"] and settings["reference"]["type"] == "segments"


def test_scenario_runs_keep_catalogue_and_effects_in_files(scenario_runs, tmp_path):
    for suffix in (".pt", ".npz"):
        loaded = sim.Runs.load(scenario_runs.save(tmp_path / f"runs{suffix}"))
        assert loaded == scenario_runs and loaded.n_catalogue == 2
    windowed = scenario_runs.windows(torch.zeros(len(scenario_runs), dtype=torch.int64), 50)[[0, 5]]
    assert torch.equal(windowed.fault_effect, scenario_runs.fault_effect[[0, 5]])
    with pytest.raises(ValueError, match="n_catalogue"):
        sim.Runs.cat([scenario_runs, dataclasses.replace(scenario_runs, n_catalogue=1)])


def test_scenario_seeds_and_validation_split_are_independent(scenario_runs):
    assert scenario() == scenario_runs
    val = scenario("scenario_val")
    other_seed = scenario(seed=1)
    for other in (val, other_seed):
        assert not torch.equal(other.q_ref[:, 0], scenario_runs.q_ref[:, 0])


def test_a_fault_that_does_not_change_the_motion_is_marked():
    # at rest (the hold before the motion), the wrist roll feels no gravity: losing its torque
    # changes nothing, while the shoulder falls at once
    cfg = plain(compose("puma560"))
    cfg["data"]["held"] = {"trajectories": 1, "samples": 70, "onset": 5, "stop": 15,
                           "motion": {"segments": 1, "duration": 0.3, "hold": 0.2},
                           "conditions": ["none", {"type": "free_swinging", "joint": 5}, "free_swinging_joint1"]}
    with pytest.warns(UserWarning, match="commanded torques saturated"):  # the falling shoulder
        runs = datasets.make_split(cfg, "held")
    assert runs.fault_names[-1] == "free_swinging_joint5" and runs.n_catalogue == 3
    assert runs.fault_class.tolist() == [0, 4, 2]
    assert runs.fault_effect[0] == 0 and runs.fault_effect[1] < 1e-9 and runs.fault_effect[2] > 0.01
    assert runs.changes_motion().tolist() == [False, False, True]
    assert runs.twins().tolist() == [-1, 0, 0]
    evident = runs.evident_labels()  # from where the fault shows: never for the wrist, at once for the shoulder
    assert evident[:2].eq(0).all() and runs.labels[1].eq(4).sum() == 10
    assert evident[2].nonzero().flatten().tolist() == list(range(5, 15))


@pytest.mark.parametrize("edit, message", [
    (lambda s: s.update(window=5), r"window: a motion of segments is a whole run"),
    (lambda s: s["motion"].update(duration=[0.5, 2.0]),
     r"motion: 2 segments of up to 2.0 s.*more than the run's 1\.5 s"),
    (lambda s: s["motion"].update(profile="cubic"), r"motion.profile: expected one of \['quintic', 'trapezoid'\]"),
    (lambda s: s.update(controller=[{"type": "lqr", "kp": 1, "kd": 1}]), r"controller\[0\].type: unknown controller"),
    (lambda s: s.update(controller={"kp": 1, "kd": 1, "ki": 1}), r"controller.ki: only a pid controller"),
    (lambda s: s.update(plant={"payload": [1.2, 0.8]}), r"plant.payload: needs 0.0 <= lo <= hi"),
    (lambda s: s.update(plant={"payload_link": 4}), r"plant.payload_link: body 4 does not exist"),
    (lambda s: s.update(plant={"friction_law": "lugre"}), r"plant.friction_law: unknown friction law 'lugre'"),
    (lambda s: s.update(plant={"friction_law": ["tanh", "sign"]}), r"plant.friction_law: the tanh law cannot be drawn"),
    (lambda s: s.update(plant={"friction_law": "stick_slip", "static_friction": [0.5, 1.2]}),
     r"plant: stick_slip.static: expected values >= 1"),
    (lambda s: s.update(conditions=[{"type": "loss_of_effectiveness", "joint": 0, "factor": 0.3}]),
     r"conditions\[0\]: bad fields for a 'loss_of_effectiveness' fault"),
    (lambda s: s.update(conditions=[{"type": "locked", "joint": 3}]), r"conditions\[0\]: joint 3 does not exist"),
])
def test_scenario_config_errors_name_the_field(edit, message):
    cfg = plain(compose("twolink"))
    spec = cfg["data"]["scenario_test"]
    spec.update(samples=150, onset=[20, 100], motion={"segments": 2, "duration": [0.3, 0.5], "hold": [0.05, 0.15]})
    edit(spec)
    with pytest.raises(ConfigError, match=message):
        datasets.make_split(cfg, "scenario_test")


def test_a_split_draws_each_trajectorys_friction_law_and_its_twins_share_it():
    """plant.friction_law as a list: each trajectory's plant has the sign law (breakaway at Coulomb)
    or stiction with its own breakaway ratio and Stribeck velocity, the same under every condition;
    joints at rest in the holds stay exactly still."""
    cfg = plain(compose("puma560"))
    cfg["data"]["sticky"] = {"trajectories": 6, "samples": 120, "onset": 60, "joint_stops": True,
                             "motion": {"segments": 1, "duration": 0.5, "hold": [0.2, 0.4], "max_displacement": 0.5,
                                        "min_displacement": 0.2},
                             "plant": {"friction_law": ["sign", "stick_slip"], "static_friction": [1.2, 1.5],
                                       "stribeck_velocity": [0.005, 0.02]},
                             "conditions": ["none", "free_swinging_joint1", {"type": "locked", "joint": 2}]}
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="simulate: .* commanded torques saturated")
        runs = datasets.make_split(cfg, "sticky")
    law = runs.settings["stick_slip"]
    static = torch.tensor(law["static"])
    assert static.shape == (18, 6) and torch.equal(static[:6], static[6:12])     # twins share the plant
    rows = static.eq(1).all(1)
    assert 0 < int(rows[:6].sum()) < 6                                           # both laws were drawn
    assert bool(((static[~rows] >= 1.2) & (static[~rows] <= 1.5)).all())
    assert runs.settings["coulomb_velocity"] == 0
    still = runs.qd_true[:6, :15]                       # the hold before the motion: stuck, not creeping
    assert torch.equal(still, torch.zeros_like(still))


def test_the_two_link_scenario_plant_has_the_coulomb_friction_its_model_lacks(scenario_runs):
    """plant.coulomb: the two-link arm's model has viscous friction only; its scenario plant sticks in
    the holds (q̇ exactly 0), which no viscous-only arm can do, and its controller's model is not it."""
    runs = scenario_runs
    assert robots.load("twolink").coulomb.abs().max() == 0
    assert runs.settings["controller"]["model_is_plant"] is False
    first_hold = runs.qd_true[:, :5]                     # every run begins with a hold of at least 0.05 s
    assert torch.equal(first_hold, torch.zeros_like(first_hold))
