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
    result = uslc.tune(DELAYED)
    # Every key, the engineer's summary and the probe included (one C++ function makes both).
    assert result.json == full
    assert result.cost < result.initial_cost
    assert result.experiments_with_probe == result.experiments + result.probe["experiments"] > 0
    assert result.probe["integrating"] is False and result.probe["time_scale"] > 0
    s = result.summary
    assert set(s["gains"]) == {"parallel", "standard"}
    assert s["gains"]["parallel"]["kp"] == result.gains.kp == s["gains"]["standard"]["kp"]
    assert s["gains"]["standard"]["ti"] == pytest.approx(result.gains.kp / result.gains.ki, rel=1e-12)
    assert s["margins_model"] == "plant model" and s["margins"]["stable"]
    for key in ("ms", "gain_margin", "phase_margin", "gain_crossover", "phase_crossover"):
        assert s["margins"][key] > 0, key
    assert s["verified"] and 1.0 <= s["ms_estimate"] < 2.0
    assert result.json["spec"]["met"] and result.json["spec"]["max_sensitivity"] == 1.6
    # A case from case_for_plant tuned on its own carries its probe too.
    assert uslc.case_for_plant(DELAYED).tune().json == full


def test_the_derived_case_refuses_what_does_not_fit():
    with pytest.raises(ValueError, match="not robust, balanced or fast"):
        uslc.case_for_plant(DELAYED, spec="quick")
    with pytest.raises(ValueError, match="amplitude"):
        uslc.case_for_plant(DELAYED, amplitude=0.0)
    with pytest.raises(uslc.Error, match="cannot hold the plant"):
        uslc.case_for_plant("-1/(s-1)")  # open-loop unstable, and of a sign no relay holds
    with pytest.raises(ValueError, match="takes no other table"):
        uslc.tune(DELAYED, learning={"cycles": 3})
    with pytest.raises(ValueError, match="spec and amplitude"):
        uslc.tune(DELAYED, spec="fast", controller={"kp": 1.0, "ki": 0.1, "kd": 0.0})
