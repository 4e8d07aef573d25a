"""One controller spec, every place: a scenario's or a tune's [controller] table builds the same
controller for simulate, for the user's own loop and for the RotorPy adapter."""

import numpy as np
import pytest

from so3control.components.controllers import controller_table
from so3control.exceptions import InputError
from so3control.loop import scenario as sc
from so3control.loop.controller_file import controller_from_file

J_CF = np.diag([1.43e-5, 1.43e-5, 2.89e-5])
TWO = """
[[controller]]
label = "pd"
type = "geometric_pd"
gains = { k_R = 12.0 }
[[controller]]
label = "smc"
type = "continuous_smc"
preset = "levant"
gains = { k_o = 9.0 }
"""


def test_a_scenarios_controller_is_the_one_its_run_uses(tmp_path):
    s = sc.load("paper").with_overrides({"controller.preset": "levant", "controller.gains.k_o": 7.5})
    path = tmp_path / "best.toml"
    path.write_text(s.to_toml())
    assert controller_table(path) == {"type": "continuous_smc", "preset": "levant", "gains": {"k_o": 7.5}}
    c = controller_from_file(path)
    assert c.gains == s.controller.gains and np.array_equal(c.J, s.controller.J)
    assert controller_table(tmp_path) == controller_table(path)  # a tuning folder: its best.toml
    # on another vehicle: the same gains, carried by the normalisation (α = tr J / tr J_REF)
    cf = controller_from_file(path, J=J_CF)
    assert cf.gains == s.controller.gains and cf.alpha == pytest.approx(np.trace(J_CF) / 0.35)


def test_several_controllers_are_picked_by_label(tmp_path):
    path = tmp_path / "best.toml"
    path.write_text(TWO)
    assert controller_from_file(path, J=J_CF, label="pd").gains.k_R == 12.0
    assert controller_from_file(path, J=J_CF, label="smc").gains.k_o == 9.0
    with pytest.raises(InputError, match="give label="):
        controller_table(path)
    with pytest.raises(InputError, match="no controller labelled 'x'"):
        controller_table(path, "x")
    with pytest.raises(InputError, match="give the vehicle's J="):
        controller_from_file(path, label="pd")


def test_the_rotorpy_adapter_flies_the_files_controller(tmp_path):
    pytest.importorskip("rotorpy")
    from rotorpy.vehicles.crazyflie_params import quad_params

    from so3control.apps.rotorpy import SO3AttitudeControl

    path = tmp_path / "best.toml"
    path.write_text(TWO)
    a = SO3AttitudeControl.from_file(quad_params, path, label="smc", aero=False)
    assert a.attitude.name == "continuous_smc" and a.attitude.gains.k_o == 9.0
    assert a.attitude.preset == "levant"
