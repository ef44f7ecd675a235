"""The public API named in the README keeps working whatever the package layout."""

import numpy as np
from dm_control.rl import control

import ilc_mj
from ilc_mj.testing import assert_converges


def test_top_level_names_load_make_run():
    spec = ilc_mj.load_task("srv02_rigid/sine", horizon_steps=200)
    assert isinstance(spec, ilc_mj.TaskSpec)
    assert isinstance(ilc_mj.make(spec), control.Environment)
    assert isinstance(ilc_mj.load("srv02_rigid/sine", horizon_steps=200), control.Environment)
    run = ilc_mj.run_controller(spec, "pd", 2)
    assert isinstance(run, ilc_mj.Run)
    assert run.e.shape == (2, 200, 1)
    # trial 1 of PD-type ILC plays u = 0: e_1 = y_d, which starts at 0 and falls
    np.testing.assert_array_equal(run.u[0], 0.0)
    assert run.max_error[0, 0] > 0.0


def test_assert_converges_is_public_and_fails_with_the_pair_named():
    try:
        assert_converges("srv02_rigid/sine", "pd", within=1, iterations=2, horizon_steps=200)
    except AssertionError as err:
        assert "srv02_rigid/sine" in str(err) and "pd" in str(err)
    else:
        raise AssertionError("PD-type ILC cannot converge in one trial: u_1 = 0")
