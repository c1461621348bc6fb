"""Sensors refuses a seed numpy would refuse later (with its own, vaguer message)."""

import numpy as np
import pytest

from fjr_pin import ParameterError, Sensors


@pytest.mark.parametrize("seed", [-1, 1.5, "3", True, None])
def test_bad_seed_is_refused_at_construction(seed):
    with pytest.raises(ParameterError, match=r"Sensors.seed: expected an integer >= 0"):
        Sensors(noise={"q": 1e-3}, seed=seed)


def test_good_seeds_draw_reproducible_noise():
    a = Sensors(noise={"q": 1e-3}, seed=np.int64(7)).generator().standard_normal(4)
    b = Sensors(noise={"q": 1e-3}, seed=7).generator().standard_normal(4)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, Sensors(seed=8).generator().standard_normal(4))


def test_cli_negative_seed_is_one_line_error(capsys, tmp_path):
    from fjr_pin.cli import main

    assert main(["run", "collision", "--seed", "-1", "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "Sensors.seed" in err and "seed=1" in err and "Traceback" not in err
    assert not any((tmp_path / "out").glob("*"))  # nothing written
