"""uslc.tune(TF) with nothing else, and uslc.case_for_plant: the case `uslc tune --plant TF`
derives, bit for bit."""

import subprocess

import pytest

import uslc
from conftest import DELAYED, cli, run_cli


def test_the_derived_case_is_the_clis_print_case():
    for spec in ("robust", "balanced", "fast"):
        printed = subprocess.run([cli(), "tune", "--plant", DELAYED, "--spec", spec, "--print-case"],
                                 capture_output=True, text=True, check=True).stdout
        case = uslc.case_for_plant(DELAYED, spec=spec)
        assert case.toml == printed
        assert case.transfer_function == DELAYED
    assert uslc.case_for_plant(DELAYED).toml == uslc.case_for_plant(DELAYED, spec="balanced").toml
    halved = uslc.case_for_plant(DELAYED, amplitude=0.5)
    assert "amplitude = 0.5\n" in halved.toml


def test_a_transfer_function_alone_tunes_as_tune_plant():
    full = run_cli("tune", "--plant", DELAYED, "--json", "--quiet")
    full.pop("summary")  # the CLI's own (tests/cli/plant.sh)
    probe = full.pop("probe")  # the probe ran in case_for_plant; the tune's keys are the tuner's
    assert full.pop("experiments_with_probe") == full["experiments"] + probe["experiments"]
    result = uslc.tune(DELAYED)
    assert result.json == full
    assert result.cost < result.initial_cost


def test_the_derived_case_refuses_what_does_not_fit():
    with pytest.raises(ValueError, match="not robust, balanced or fast"):
        uslc.case_for_plant(DELAYED, spec="quick")
    with pytest.raises(ValueError, match="amplitude"):
        uslc.case_for_plant(DELAYED, amplitude=0.0)
    with pytest.raises(uslc.Error, match="unstable"):
        uslc.case_for_plant("1/(s-1)")
    with pytest.raises(ValueError, match="takes no other table"):
        uslc.tune(DELAYED, learning={"cycles": 3})
    with pytest.raises(ValueError, match="spec and amplitude"):
        uslc.tune(DELAYED, spec="fast", controller={"kp": 1.0, "ki": 0.1, "kd": 0.0})
