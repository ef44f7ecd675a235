"""P-type ILC on the rigid servo against the lifted linear model (no thesis involved).

The SRV02 model is linear in (θ, θ̇, V): viscous damping, affine back-EMF and a voltage
gain, no friction (this task) and no contact. MuJoCo's linearisation about rest is then
exact up to finite-difference error, so the error after one P-type update predicted by
the lifted model must match the simulated trial to round-off: centred differences with
ε = 1e-6 are exact for a linear map up to ~1e-10 relative, and float accumulation over
1000 samples adds ~1e-12; we allow 1e-7 of max|e| (and the controls stay well inside
±10 V, so no clamping makes it nonlinear).
"""

import mujoco
import numpy as np

import ilc_mj
from ilc_mj.control.laws import classic as laws
from ilc_mj.control.lifted import lifted_matrix, linearize, markov_parameters
from ilc_mj.control.registry import make_policy
from ilc_mj.run.runner import run_trials

N = 1000  # samples: a 2 s trial keeps G small
P_GAIN = 0.5
LEAD = 1


def test_one_p_type_update_matches_the_lifted_model():
    spec = ilc_mj.load_task(
        "srv02_rigid/sine", horizon_steps=N, **{"controllers.p.p": P_GAIN, "controllers.p.lead": LEAD}
    )
    env = ilc_mj.make(spec)
    policy = make_policy(spec.controllers["p"], env)
    run = run_trials(env, policy, 2, outputs=spec.outputs)
    e1, e2 = run.e[0, :, 0], run.e[1, :, 0]

    env.reset()
    physics = env.physics
    model, data = physics.model.ptr, mujoco.MjData(physics.model.ptr)
    mujoco.mj_forward(model, data)  # rest at θ = 0, u = 0
    n_sub = round(spec.control_timestep / model.opt.timestep)
    a, b, c, d = linearize(model, data, n_sub)
    angle_row = model.sensor_adr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, "servo_angle")]
    g = lifted_matrix(markov_parameters(a, b, c[[angle_row]], d[[angle_row]], N))

    # Trial 1 plays u = 0 from rest, so y_1 = 0 and e_1 = y_d.
    np.testing.assert_array_equal(run.u[0], 0.0)
    u2 = laws.p_type_update(np.zeros((N, 1)), e1[:, None], P_GAIN, LEAD)[:, 0]
    np.testing.assert_allclose(run.u[1, :, 0], u2, rtol=0, atol=1e-15)
    assert np.max(np.abs(u2)) < 10.0
    predicted = e1 - g @ u2
    tol = 1e-7 * np.max(np.abs(e1))
    worst = np.max(np.abs(predicted - e2))
    assert worst <= tol, f"lifted-model prediction off by {worst:.3e} (tolerance {tol:.3e})"
    # and the update did something measurable
    assert np.max(np.abs(e2 - e1)) > 1e3 * tol


def test_first_markov_parameter_is_the_one_step_response():
    env = ilc_mj.load("srv02_rigid/sine")
    env.reset()
    model = env.physics.model.ptr
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    a, b, c, d = linearize(model, data, 2)
    h1 = (c @ b)[0, 0]
    # one 2 ms step of 1 V from rest, simulated
    data.ctrl[:] = 1.0
    mujoco.mj_step(model, data, 2)
    mujoco.mj_forward(model, data)
    assert h1 > 0 and abs(h1 - data.sensordata[0]) < 1e-9 * max(1.0, abs(h1)) + 1e-12
