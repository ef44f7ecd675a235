"""Physics tests of the MJCF plants in models/ (one claim per test; mujoco + numpy + scipy).

Every number a test compares against is either derived here from the published constants
(Quanser SRV02 and QDrone data, thesis Table 3.1) or is a target listed in
models/README.md (Quanser's first-order speed model K = 1.53 rad/(V·s), τ = 27.2 ms with the bar;
the Euler–Bernoulli beam with tip mass, 1.898 / 16.33 Hz).
"""

from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
from scipy.linalg import eigh
from scipy.optimize import brentq

from ilc_mj.config import load_task, task_names
from ilc_mj.plants import flex_chain, plant_names, srv02_flex

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
MODEL_NAMES = plant_names()  # the plant registry: every models/<stem>.xml with its module


def _control_period(plant: str) -> float:
    """Returns the control period Δ (s) the plant's tasks run at (the longest, should they
    differ); a plant without tasks yet steps at its model's timestep."""
    periods = [load_task(t).control_timestep for t in task_names() if t.split("/")[0] == plant]
    if periods:
        return max(periods)
    return mujoco.MjModel.from_xml_path(str(MODELS / f"{plant}.xml")).opt.timestep


CONTROL_PERIOD = {name: _control_period(name) for name in MODEL_NAMES}

# Quanser SRV02, high gear (models/README.md, "SRV02").
RM, KT, KM, KG, ETA_G, ETA_M = 2.6, 7.68e-3, 7.68e-3, 70.0, 0.90, 0.69
JM, JTACH, JGEARS, BEQ = 3.90e-7, 7.06e-8, 5.28e-5, 0.015
J_BAR, J_CLAMP = 1.993e-4, 2e-4
AM = ETA_G * ETA_M * KT * KG / RM
BEMF = ETA_G * ETA_M * KT * KM * KG**2 / RM
J_EQ = ETA_G * KG**2 * (JM + JTACH) + JGEARS

# Flexible link, thesis Table 3.1.
RHO, LENGTH, EI, TIP_MASS = 0.1354, 0.435, 0.181, 0.0324
BEAM_HZ = (1.898, 16.33)

# Quanser QDrone, first generation (models/README.md, "QDrone").
QD_MASS, QD_INERTIA, GRAVITY = 1.121, (1.0e-2, 8.2e-3, 1.48e-2), 9.81
ROTOR_XY = {1: (-0.0879, -0.1068), 2: (0.0879, -0.1068), 3: (-0.0879, 0.1068), 4: (0.0879, 0.1068)}
# Spin seen from above, as documented in models/README.md. A rotor spinning CW pushes the
# airframe CCW: its reaction yaw torque is +z.
SPIN = {1: "CW", 2: "CCW", 3: "CCW", 4: "CW"}
YAW_PER_THRUST = 0.01234


def flex_model(segments: int | None = None) -> mujoco.MjModel:
    """Returns the flexible-link plant with N = ``segments`` (None: the default N)."""
    options = srv02_flex.ModelOptions() if segments is None else srv02_flex.ModelOptions(segments=segments)
    return srv02_flex.build_model(options)


def load(name: str) -> mujoco.MjModel:
    if name == "srv02_flex":  # the MJCF is the plant without its link: the builder adds the chain
        return flex_model()
    return mujoco.MjModel.from_xml_path(str(MODELS / f"{name}.xml"))


def full_mass_matrix(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    mass = np.zeros((model.nv, model.nv))
    mujoco.mj_fullM(model, data, mass)
    return mass


def hover_data(model: mujoco.MjModel) -> mujoco.MjData:
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, model.key("hover").id)
    mujoco.mj_forward(model, data)
    return data


def warnings_of(data: mujoco.MjData) -> dict[str, int]:
    return {mujoco.mjtWarning(i).name: int(w.number) for i, w in enumerate(data.warning) if w.number}


# --------------------------------------------------------------------------- every model


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_control_period_is_a_multiple_of_the_timestep(name):
    h = load(name).opt.timestep
    steps = round(CONTROL_PERIOD[name] / h)
    assert steps >= 1 and abs(steps * h - CONTROL_PERIOD[name]) < 1e-12, (
        f"{name}: control period {CONTROL_PERIOD[name]} s is not a multiple of timestep {h}"
    )


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_every_element_is_named(name):
    model = load(name)
    kinds = {
        "body": (mujoco.mjtObj.mjOBJ_BODY, model.nbody, 1),
        "joint": (mujoco.mjtObj.mjOBJ_JOINT, model.njnt, 0),
        "geom": (mujoco.mjtObj.mjOBJ_GEOM, model.ngeom, 0),
        "site": (mujoco.mjtObj.mjOBJ_SITE, model.nsite, 0),
        "actuator": (mujoco.mjtObj.mjOBJ_ACTUATOR, model.nu, 0),
        "sensor": (mujoco.mjtObj.mjOBJ_SENSOR, model.nsensor, 0),
        "light": (mujoco.mjtObj.mjOBJ_LIGHT, model.nlight, 0),
        "key": (mujoco.mjtObj.mjOBJ_KEY, model.nkey, 0),
    }
    for kind, (obj, count, first) in kinds.items():
        for i in range(first, count):
            assert mujoco.mj_id2name(model, obj, i), f"{name}: {kind} {i} has no name"


@pytest.mark.parametrize("name", MODEL_NAMES)
def test_random_controls_run_without_warnings(name):
    model = load(name)
    data = mujoco.MjData(model)
    # every plant starts from its first keyframe (the loader's default open-loop input too)
    assert model.nkey >= 1, f"{name}: no keyframe"
    mujoco.mj_resetDataKeyframe(model, data, 0)
    rng = np.random.default_rng(20240607)
    low, high = model.actuator_ctrlrange.T
    substeps = round(CONTROL_PERIOD[name] / model.opt.timestep)
    for _ in range(round(1.0 / CONTROL_PERIOD[name])):
        data.ctrl[:] = rng.uniform(low, high)
        mujoco.mj_step(model, data, nstep=substeps)
    assert not warnings_of(data), f"{name}: MuJoCo warnings {warnings_of(data)}"
    for field in ("qpos", "qvel", "act", "sensordata"):
        assert np.all(np.isfinite(getattr(data, field))), f"{name}: non-finite {field}"


# --------------------------------------------------------------------------- SRV02


@pytest.mark.parametrize("name", ("srv02_rigid", "srv02_flex"))
def test_srv02_drive_constants_follow_quanser(name):
    model = load(name)
    act, joint = model.actuator("servo_voltage"), model.joint("servo")
    assert act.gainprm[0] == pytest.approx(AM, rel=1e-5), f"{name}: Am"
    assert model.actuator_biastype[act.id] == mujoco.mjtBias.mjBIAS_AFFINE, (
        f"{name}: biastype must be affine or the back-EMF term is ignored"
    )
    assert act.biasprm[:3] == pytest.approx([0, 0, -BEMF], rel=1e-5), f"{name}: Bemf"
    assert model.dof_damping[joint.dofadr[0]] == pytest.approx(BEQ), f"{name}: Beq"
    assert model.dof_armature[joint.dofadr[0]] == pytest.approx(ETA_G * KG**2 * (JM + JTACH), rel=1e-6), (
        f"{name}: reflected rotor inertia"
    )
    assert tuple(act.ctrlrange) == (-10, 10), f"{name}: ctrlrange"


def test_srv02_rigid_joint_inertia_is_jeq_plus_bar():
    model = load("srv02_rigid")
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    j_total = full_mass_matrix(model, data)[0, 0]
    assert j_total == pytest.approx(J_EQ + J_BAR, rel=1e-6), (
        f"srv02_rigid: inertia at the load shaft {j_total:.6e} != Jeq + Jbar {J_EQ + J_BAR:.6e}"
    )
    assert J_EQ == pytest.approx(2.084e-3, rel=1e-3), "Quanser Jeq from the constants"


def step_response(name: str, seconds: float) -> tuple[np.ndarray, np.ndarray]:
    """Returns (time, hub speed) after a 1 V step from rest; speed is qvel at that time."""
    model = load(name)
    data = mujoco.MjData(model)
    data.ctrl[0] = 1.0
    steps = round(seconds / model.opt.timestep)
    time, speed = np.zeros(steps + 1), np.zeros(steps + 1)
    for i in range(1, steps + 1):
        mujoco.mj_step(model, data)
        time[i], speed[i] = data.time, data.qvel[0]
    return time, speed


@pytest.mark.parametrize("name,seconds", [("srv02_rigid", 0.3), ("srv02_flex", 3.0)])
def test_srv02_speed_gain(name, seconds):
    _, speed = step_response(name, seconds)
    gain = speed[-1]
    assert gain == pytest.approx(AM / (BEQ + BEMF), rel=0.02), (
        f"{name}: speed gain {gain:.4f} rad/(V s) vs Am/(Beq+Bemf) {AM / (BEQ + BEMF):.4f}"
    )
    assert gain == pytest.approx(1.53, rel=0.02), f"{name}: speed gain {gain:.4f} vs 1.53"


def test_srv02_rigid_time_constant():
    time, speed = step_response("srv02_rigid", 0.3)
    target = 0.632 * speed[-1]
    i = int(np.argmax(speed >= target))
    tau = np.interp(target, speed[i - 1 : i + 1], time[i - 1 : i + 1])
    expected = (J_EQ + J_BAR) / (BEQ + BEMF)
    assert tau == pytest.approx(expected, rel=0.05), (
        f"srv02_rigid: tau {tau:.5f} s vs Jtotal/(Beq+Bemf) {expected:.5f} s"
    )
    assert tau == pytest.approx(0.0272, rel=0.05), f"srv02_rigid: tau {tau:.5f} vs 0.0272 s"


def test_srv02_rigid_and_flex_share_the_hub():
    rigid, flex = load("srv02_rigid"), load("srv02_flex")
    for field in ("actuator_gainprm", "actuator_biasprm", "actuator_ctrlrange"):
        assert np.array_equal(getattr(rigid, field), getattr(flex, field)), field
    hub_r, hub_f = rigid.body("hub"), flex.body("hub")
    assert hub_r.mass == hub_f.mass and np.array_equal(hub_r.inertia, hub_f.inertia)
    assert flex.body("clamp").inertia[2] == pytest.approx(J_CLAMP), "FLEXGAGE clamp inertia"


# --------------------------------------------------------------------------- flexible link


def beam_lambdas(mu: float, count: int = 2) -> list[float]:
    def f(x):
        return (
            1
            + math.cos(x) * math.cosh(x)
            + mu * x * (math.cos(x) * math.sinh(x) - math.sin(x) * math.cosh(x))
        )

    grid = np.linspace(0.1, 15, 3000)
    values = [f(x) for x in grid]
    roots = [
        brentq(f, a, b)
        for a, b, fa, fb in zip(grid[:-1], grid[1:], values[:-1], values[1:], strict=True)
        if fa * fb < 0
    ]
    return roots[:count]


def beam_hz(count: int = 2) -> np.ndarray:
    lams = np.array(beam_lambdas(TIP_MASS / (RHO * LENGTH), count))
    return lams**2 * math.sqrt(EI / (RHO * LENGTH**4)) / (2 * math.pi)


def test_beam_characteristic_equation_gives_the_targets():
    hz = beam_hz()
    assert hz == pytest.approx(BEAM_HZ, rel=5e-4), f"clamped-free beam with tip mass: {hz}"


def hub_locked_hz(model: mujoco.MjModel) -> np.ndarray:
    """Returns the undamped hub-locked chain frequencies [Hz] from K v = w² M v."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    dofs = [model.joint(f"flex_{i}").dofadr[0] for i in range(1, model.njnt)]
    mass = full_mass_matrix(model, data)[np.ix_(dofs, dofs)]
    stiffness = np.diag([model.jnt_stiffness[model.dof_jntid[d]] for d in dofs])
    return np.sqrt(eigh(stiffness, mass, eigvals_only=True)) / (2 * math.pi)


@pytest.mark.parametrize("segments", [None, 6, 16, 20])
def test_flex_hub_locked_modes_match_the_beam(segments):
    model = flex_model(segments)
    hz = hub_locked_hz(model)[:2]
    error = hz / beam_hz() - 1
    label = "default N" if segments is None else f"N={segments}"
    assert np.all(np.abs(error) < 0.02), (
        f"srv02_flex ({label}): modes {hz} Hz, errors {100 * error} % vs {beam_hz()} Hz"
    )


def test_flex_default_model_has_the_default_n_and_the_table_3_1_constants():
    default = srv02_flex.ModelOptions().segments
    assert default >= 10, "default N must be at least 10"
    model = flex_model()
    assert model.njnt - 1 == default and model.numeric("flex_segments").data[0] == default
    constants = {n: model.numeric(n).data[0] for n in ("flex_rho", "flex_length", "flex_ei", "flex_tip_mass")}
    assert constants == {"flex_rho": RHO, "flex_length": LENGTH, "flex_ei": EI, "flex_tip_mass": TIP_MASS}


def test_flex_base_mjcf_has_no_link_and_the_builder_checks_n():
    spec = mujoco.MjSpec.from_file(str(MODELS / "srv02_flex.xml"))
    assert spec.body("link_0") is None and spec.body("clamp") is not None, "the chain is built, not written"
    with pytest.raises(ValueError, match="segments"):
        flex_chain.add_link(spec, 1)


@pytest.mark.parametrize("segments", [6, 10, 16])
def test_flex_chain_mass_and_stiffness(segments):
    model = flex_model(segments)
    links = [model.body(f"link_{i}").id for i in range(segments + 1)]
    link_mass = model.body_mass[links].sum()
    assert link_mass == pytest.approx(RHO * LENGTH, rel=1e-6), f"N={segments}: link mass"
    assert model.body("tip_mass").mass[0] == pytest.approx(TIP_MASS), f"N={segments}: m_t"
    k = [model.joint(f"flex_{i}").stiffness[0] for i in range(1, segments + 1)]
    assert k == pytest.approx([EI * segments / LENGTH] * segments, rel=1e-6), (
        f"N={segments}: hinge stiffness != EI/dl"
    )
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    tip = data.site("tip").xpos - data.body("hub").xpos
    assert tip[:2] == pytest.approx([LENGTH, 0], abs=1e-9), f"N={segments}: tip not at x = l"
    hinges = [model.body(f"link_{i}").pos[0] for i in range(1, segments + 1)]
    assert np.cumsum(hinges) == pytest.approx((np.arange(segments) + 0.5) * LENGTH / segments), (
        f"N={segments}: hinges not at the segment middles (i - 1/2) dl"
    )
    # stiffness-proportional damping c = beta k, beta = 2 zeta_1 / omega_1 (first beam mode)
    beta = 2 * model.numeric("flex_damping_ratio").data[0] / (2 * math.pi * beam_hz(1)[0])
    ratios = [model.joint(f"flex_{i}").damping[0] / k[i - 1] for i in range(1, segments + 1)]
    assert ratios == pytest.approx([beta] * segments, rel=1e-6), f"N={segments}: damping != beta k"


@pytest.mark.parametrize("segments", [6, 16])
def test_flex_random_controls_run_without_warnings_for_other_n(segments):
    model = flex_model(segments)
    data = mujoco.MjData(model)
    rng = np.random.default_rng(20240607)
    substeps = round(CONTROL_PERIOD["srv02_flex"] / model.opt.timestep)
    assert abs(substeps * model.opt.timestep - CONTROL_PERIOD["srv02_flex"]) < 1e-12
    low, high = model.actuator_ctrlrange.T
    for _ in range(round(1.0 / CONTROL_PERIOD["srv02_flex"])):
        data.ctrl[:] = rng.uniform(low, high)
        mujoco.mj_step(model, data, nstep=substeps)
    assert not warnings_of(data) and np.all(np.isfinite(data.qpos)), f"N={segments}: {warnings_of(data)}"


def test_flex_free_vibration_at_the_first_mode_and_sensor_rates():
    model = load("srv02_flex")
    model.dof_armature[model.joint("servo").dofadr[0]] = 1e6  # lock the hub
    data = mujoco.MjData(model)
    data.xfrc_applied[model.body("tip_mass").id, 1] = 0.005 / model.opt.timestep  # 5 mN s
    mujoco.mj_step(model, data)
    data.xfrc_applied[:] = 0
    h = model.opt.timestep
    steps = round(4.0 / h)
    deflection, rate = np.zeros(steps), np.zeros(steps)
    for i in range(steps):
        mujoco.mj_step(model, data)
        mujoco.mj_forward(model, data)  # sensors at the state just reached
        deflection[i] = data.sensor("tip_deflection").data[1]
        rate[i] = data.sensor("tip_deflection_rate").data[1]
    later = deflection[steps // 4 :]  # mode 2 (zeta about 9 %) has died out after 1 s
    up = np.flatnonzero((later[:-1] < 0) & (later[1:] >= 0))
    hz = (len(up) - 1) / ((up[-1] - up[0]) * h)
    assert hz == pytest.approx(BEAM_HZ[0], rel=0.02), f"srv02_flex: free vibration {hz:.4f} Hz"
    derivative = np.gradient(later, h)[1:-1]
    rate = rate[steps // 4 :][1:-1]
    assert np.max(np.abs(derivative - rate)) < 0.01 * np.max(np.abs(rate)), (
        "srv02_flex: tip_deflection_rate[1] is not d/dt tip_deflection[1]"
    )


# --------------------------------------------------------------------------- QDrone / gimbal


def test_qdrone_mass_inertia_and_rotor_sites():
    model = load("qdrone")
    assert model.body_mass.sum() == pytest.approx(QD_MASS, abs=1e-12), "qdrone: total mass"
    assert model.body("qdrone").inertia == pytest.approx(QD_INERTIA), "qdrone: inertia"
    for i, (x, y) in ROTOR_XY.items():
        assert model.site(f"rotor_{i}").pos[:2] == pytest.approx([x, y]), f"rotor_{i} site"
        assert model.actuator(f"rotor_{i}").dynprm[0] == pytest.approx(0.04), "40 ms lag"
        assert tuple(model.actuator(f"rotor_{i}").ctrlrange) == (0, 5.5), "ctrlrange"


def test_qdrone_hover_keyframe_is_an_equilibrium():
    model = load("qdrone")
    data = hover_data(model)
    assert data.ctrl == pytest.approx([QD_MASS * GRAVITY / 4] * 4), "hover ctrl != m g / 4"
    assert np.max(np.abs(data.qacc)) < 1e-3, f"qdrone hover: qacc {data.qacc}"
    start = data.qpos.copy()
    mujoco.mj_step(model, data, nstep=round(1.0 / model.opt.timestep))
    drift = np.linalg.norm(data.qpos[:3] - start[:3])
    assert drift < 3e-3, f"qdrone hover: drifted {drift:.2e} m in 1 s"


def allocation(model: mujoco.MjModel, data: mujoco.MjData) -> np.ndarray:
    """Returns the 4x4 [thrust, roll, pitch, yaw] x rotor map from MuJoCo's actuator moments.

    At identity orientation the free joint's rows are world force (0:3) and body torque (3:6).
    """
    moment = np.zeros((model.nu, model.nv))
    mujoco.mju_sparse2dense(
        moment, data.actuator_moment, data.moment_rownnz, data.moment_rowadr, data.moment_colind
    )
    return moment[:, [2, 3, 4, 5]].T


def test_qdrone_allocation_has_rank_4_and_matches_geometry():
    model = load("qdrone")
    data = hover_data(model)
    matrix = allocation(model, data)
    assert np.linalg.matrix_rank(matrix) == 4, f"qdrone allocation rank < 4:\n{matrix}"
    reaction = {"CW": YAW_PER_THRUST, "CCW": -YAW_PER_THRUST}
    expected = np.array(
        [
            [1, 1, 1, 1],
            [ROTOR_XY[i][1] for i in range(1, 5)],
            [-ROTOR_XY[i][0] for i in range(1, 5)],
            [reaction[SPIN[i]] for i in range(1, 5)],
        ]
    )
    assert matrix == pytest.approx(expected, abs=1e-12), f"qdrone allocation:\n{matrix}"


def run_pattern(name: str, delta: dict[int, float], seconds: float) -> mujoco.MjData:
    """Steps from hover with ctrl = hover + delta[rotor] and returns the final data."""
    model = load(name)
    data = hover_data(model)
    for i, d in delta.items():
        data.ctrl[model.actuator(f"rotor_{i}").id] += d
    mujoco.mj_step(model, data, nstep=round(seconds / model.opt.timestep))
    return data


def yaw_pattern(delta: float) -> dict[int, float]:
    """Returns +delta on the CCW pair and -delta on the CW pair."""
    return {i: delta if SPIN[i] == "CCW" else -delta for i in SPIN}


def test_qdrone_yaw_pattern_yaws_with_the_documented_sign():
    data = run_pattern("qdrone", yaw_pattern(0.2), 0.5)
    gyro = data.sensor("imu_gyro").data
    # More thrust (so more drag torque) on the CCW rotors turns the airframe CW: negative z.
    assert gyro[2] < -0.1, f"qdrone yaw pattern: yaw rate {gyro[2]:.4f} rad/s, expected < 0"
    assert np.max(np.abs(gyro[:2])) < 1e-6 * abs(gyro[2]), f"qdrone yaw: roll/pitch {gyro}"
    assert abs(data.qacc[2]) < 1e-9, "qdrone yaw pattern changed the total thrust"


def test_qdrone_roll_and_pitch_patterns():
    left = {i: (0.05 if ROTOR_XY[i][1] > 0 else -0.05) for i in ROTOR_XY}
    gyro = run_pattern("qdrone", left, 0.2).sensor("imu_gyro").data
    assert gyro[0] > 0.1 and max(abs(gyro[1]), abs(gyro[2])) < 1e-6 * gyro[0], (
        f"qdrone: more thrust on the left rotors must roll +x, gyro {gyro}"
    )
    back = {i: (0.05 if ROTOR_XY[i][0] < 0 else -0.05) for i in ROTOR_XY}
    gyro = run_pattern("qdrone", back, 0.2).sensor("imu_gyro").data
    assert gyro[1] > 0.1 and max(abs(gyro[0]), abs(gyro[2])) < 1e-6 * gyro[1], (
        f"qdrone: more thrust on the back rotors must pitch +y (nose down), gyro {gyro}"
    )


def test_gimbal_carries_the_same_drone():
    drone, gimbal = load("qdrone"), load("gimbal")
    assert gimbal.nv == 2 and gimbal.nu == 4, "gimbal must have 2 DOFs and only the rotors"
    assert gimbal.body("qdrone").mass == drone.body("qdrone").mass, "drone mass differs"
    assert np.array_equal(gimbal.body("qdrone").inertia, drone.body("qdrone").inertia)
    for field in ("actuator_gear", "actuator_dynprm", "actuator_gainprm", "actuator_ctrlrange"):
        assert np.array_equal(getattr(gimbal, field), getattr(drone, field)), field
    for i in range(1, 5):
        assert np.array_equal(gimbal.site(f"rotor_{i}").pos, drone.site(f"rotor_{i}").pos)


def test_gimbal_hover_is_an_equilibrium_with_com_on_the_roll_axis():
    model = load("gimbal")
    data = hover_data(model)
    assert np.max(np.abs(data.qacc)) < 1e-9, f"gimbal hover: qacc {data.qacc}"
    roll = model.joint("roll").id
    assert data.xipos[model.body("qdrone").id] == pytest.approx(data.xanchor[roll], abs=1e-12)
    assert model.jnt_axis[roll] == pytest.approx([1, 0, 0]), "roll about drone x"


@pytest.mark.parametrize(
    "axis,pattern",
    [
        ("roll", {1: -0.1, 2: -0.1, 3: 0.1, 4: 0.1}),
        ("yaw", yaw_pattern(0.5)),
    ],
)
def test_gimbal_responds_only_on_the_commanded_axis(axis, pattern):
    model = load("gimbal")
    start = hover_data(model).body("qdrone").xpos.copy()
    data = run_pattern("gimbal", pattern, 0.5)
    other = "yaw" if axis == "roll" else "roll"
    moved = data.sensor(f"{axis}_angle").data[0]
    sign = 1 if axis == "roll" else -1  # left thrust rolls +x; CCW-pair thrust yaws -z
    assert sign * moved > 0.05, f"gimbal {axis} pattern: {axis}_angle {moved:.4f} rad"
    assert abs(data.sensor(f"{other}_angle").data[0]) < 1e-6, f"gimbal {axis}: {other} moved"
    assert data.body("qdrone").xpos == pytest.approx(start, abs=1e-12), "drone CoM moved"
