"""A per-joint scenario option of the wrong length is a ParameterError naming the option.

(It used to surface as numpy's broadcast ValueError from deep inside the arm-derived
defaults.) The one-joint pendulum gets two or three values: none must run.
"""

import inspect

import pytest

import sims
from fjr_pin import ParameterError

OPTIONS = ("kp", "kd", "stiffness", "motor_inertia")
CASES = [
    (name, opt)
    for name in ("seed-dob", "friction-observer", "collision", "tomei-pd", "dob-frequency")
    for opt in OPTIONS
    if opt in inspect.signature(sims.load_scenario(name).run).parameters
]


@pytest.mark.parametrize(("name", "option"), CASES)
def test_wrong_length_option_names_itself(name, option):
    with pytest.raises(ParameterError, match=rf"^{option}\b.*expected shape \(1,\)"):
        sims.run(name, robot="pendulum_1dof", **{option: [1.0, 2.0]})
