"""uslc.tune and uslc.Case: the CLI's tuner and case reader, from Python."""

import json
import os
import pathlib
import threading
import time
import _thread

import numpy as np
import pytest

import uslc
from conftest import CASE_TOML, CONTROLLER, DELAYED, EXPERIMENT, LEARNING, SOURCE_DIR, run_cli


@pytest.fixture(scope="module")
def cli_result(tmp_path_factory):
    case = tmp_path_factory.mktemp("case") / "delayed.toml"
    case.write_text(CASE_TOML)
    full = run_cli("tune", str(case), "--json", "--quiet")
    # Every key, the engineer's summary (both gain forms, margins on the plant model) included,
    # which uslc.tune returns bit for bit.
    assert full["summary"]["gains"]["parallel"]["kp"] == full["best"]["gains"]["kp"]
    assert full["summary"]["margins_model"] == "plant model"
    return full


def test_tune_matches_the_cli_bit_for_bit(cli_result):
    records = []
    result = uslc.tune(DELAYED, experiment=EXPERIMENT, controller=CONTROLLER, learning=LEARNING,
                       on_cycle=records.append)
    assert result.json == cli_result  # every field of every cycle, floats exactly
    assert records == result.history  # on_cycle saw each record as it ended
    assert result.history == cli_result["history"]
    assert tuple(result.gains) == tuple(cli_result["best"]["gains"][k] for k in ("kp", "ki", "kd", "n"))
    assert result.cost == cli_result["best"]["cost"]
    assert result.cost < result.initial_cost  # it learned something
    assert len(result.responses) == len(result.history)  # the verification's are not kept
    assert result.responses[0]["y"].shape == (2001,)


def test_case_from_text_and_from_file_tune_as_the_cli(cli_result, tmp_path):
    from_text = uslc.Case.from_toml(CASE_TOML)
    assert from_text.name == "delayed" and from_text.transfer_function == DELAYED
    assert from_text.gains == uslc.Gains(1.0, 0.1, 0.5, 100.0)
    assert from_text.tune().json == cli_result
    path = tmp_path / "delayed.toml"
    path.write_text(CASE_TOML)
    assert uslc.Case.from_toml(path).source == str(path)


def test_shipped_cases_are_found_from_any_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    case = uslc.Case.from_toml("cases/g1-paper.toml")
    assert case.gains[:3] == (90.0, 3.0, 1.0)
    assert pathlib.Path(uslc.shipped_policy_path()).is_file()


def simulate_with_step(calls):
    """A callable plant: the delayed process simulated by uslc.step, recording its calls."""

    def plant(gains, experiment):
        calls.append((gains, experiment))
        r = uslc.step(DELAYED, pid=gains, duration=experiment["duration"], ts=experiment["sample_time"])
        return r.t, r.y, r.u

    return plant


def test_a_callable_plant_tunes_as_the_simulated_one(cli_result):
    calls = []
    result = uslc.tune(simulate_with_step(calls), experiment=EXPERIMENT, controller=CONTROLLER,
                       learning=LEARNING)
    # The same samples give the same tune, bit for bit, up to the first experiment the simulation
    # aborts at a safety bound: a plant function cannot be stopped mid-experiment, so its whole
    # reply comes back, marked unsafe (docs/TUNING.md, "Abort within an experiment").
    sim = cli_result["history"]
    first = next((i for i, h in enumerate(sim) if h["aborted"]), len(sim))
    assert result.json["history"][:first] == sim[:first]
    assert first == len(sim) or result.json["history"][first]["unsafe"]
    assert len(calls) == result.experiments
    # No plant model: the summary's margins are the verification's, on the model it identified.
    v, s = result.verification, result.summary
    assert v["identified_model"] and v["margins"]["stable"], v  # a linear plant: a model fits
    assert s["margins_model"] == "identified model" and s["margins"] == v["margins"]
    gains, experiment = calls[0]
    assert isinstance(gains, uslc.Gains) and gains == (1.0, 0.1, 0.5, 100.0)
    assert experiment["duration"] == 40.0 and experiment["sample_time"] == 0.02
    assert experiment["disturbance_time"] == float("inf")
    assert [e["id"] for _, e in calls] == list(range(1, len(calls) + 1))
    assert experiment["controller"]["anti_windup"] == "clamping"


def test_a_callable_plant_may_be_any_simulator():
    # A first-order lag by forward Euler in numpy, tuned as a PI loop.
    def lag(gains, experiment):
        ts, n = experiment["sample_time"], int(round(experiment["duration"] / experiment["sample_time"])) + 1
        t = np.arange(n) * ts
        y, u, x, integral = np.zeros(n), np.zeros(n), 0.0, 0.0
        for k in range(n):
            y[k] = x
            e = 1.0 - x
            integral += e * ts
            u[k] = gains.kp * e + gains.ki * integral
            x += ts * (u[k] - x) / 2.0
        return t, y, u

    result = uslc.tune(lag, experiment={"duration": 10.0, "sample_time": 0.01},
                       controller={"kp": 0.5, "ki": 0.1, "kd": 0.0, "fixed": ["kd"]},
                       learning={"cycles": 8})
    # 8 learning experiments at most, and the verification's (at most 3).
    assert result.experiments <= 8 + 3 and result.cost < result.initial_cost


class PlantBroke(Exception):
    pass


def test_an_exception_in_the_plant_ends_the_tune_and_is_raised_again():
    calls = []

    def plant(gains, experiment):
        calls.append(experiment["id"])
        if experiment["id"] == 3:
            raise PlantBroke("the rig tripped")
        return simulate_with_step([])(gains, experiment)

    with pytest.raises(PlantBroke, match="the rig tripped") as error:
        uslc.tune(plant, experiment=EXPERIMENT, controller=CONTROLLER, learning=LEARNING)
    assert calls == [1, 2, 3]  # nothing ran after it
    assert "plant" in "".join(str(f.name) for f in error.traceback)  # the plant's own traceback
    # and the next tune runs as usual
    assert len(uslc.tune(simulate_with_step([]), experiment=EXPERIMENT, controller=CONTROLLER,
                         learning={"cycles": 2}).history) == 2


def test_an_exception_in_on_cycle_ends_the_tune():
    seen = []

    def on_cycle(record):
        seen.append(record["cycle"])
        if len(seen) == 2:
            raise RuntimeError("enough")

    with pytest.raises(RuntimeError, match="enough"):
        uslc.tune(DELAYED, experiment=EXPERIMENT, controller=CONTROLLER, learning=LEARNING,
                  on_cycle=on_cycle)
    assert seen == [0, 1]


@pytest.mark.parametrize("reply, message", [
    (lambda t: None, "expected (t, y, u) or (t, y, u, diverged) back"),
    (lambda t: (t, t[:-1], t), "t, y and u differ in length"),
    (lambda t: (t[::-1], t, t), "t is not strictly increasing"),
    (lambda t: (t, "no", t), "y: expected an array of numbers"),
])
def test_a_bad_reply_of_the_plant_is_a_value_error(reply, message):
    def plant(gains, experiment):
        return reply(np.arange(0.0, experiment["duration"], experiment["sample_time"]))

    with pytest.raises(ValueError) as error:
        uslc.tune(plant, experiment=EXPERIMENT, controller=CONTROLLER, learning=LEARNING)
    assert "plant function" in str(error.value) and "experiment 1" in str(error.value)
    assert message in str(error.value)


def cli_message(tmp_path, toml_text):
    """The CLI's one-line error for a case file, without the file's name and line number."""
    case = tmp_path / "bad.toml"
    case.write_text(toml_text)
    code, stderr = run_cli("tune", str(case), "--quiet")
    assert code == 2
    line = stderr.strip().splitlines()[-1]
    prefix = f"uslc: error: {case}: "
    assert line.startswith(prefix), line
    message = line[len(prefix):]
    return message.split(" (line ")[0]


@pytest.mark.parametrize("tables, toml_text", [
    (dict(learning={"cyles": 5}), "[learning]\ncyles = 5\n"),
    (dict(controller={"kp": "1", "ki": 0.1, "kd": 0.5}), '[controller]\nkp = "1"\nki = 0.1\nkd = 0.5\n'),
    (dict(controller={"ki": 0.1, "kd": 0.5}), "[controller]\nki = 0.1\nkd = 0.5\n"),
    (dict(experiment={"duration": -1.0, "sample_time": 0.02}), "[experiment]\nduration = -1.0\nsample_time = 0.02\n"),
    (dict(learning={"method": "gradient"}), '[learning]\nmethod = "gradient"\n'),
    (dict(target={"overshoot": -0.1}), "[target]\novershoot = -0.1\n"),
])
def test_bad_tables_raise_the_clis_message(tmp_path, tables, toml_text):
    base = {"controller": CONTROLLER, "experiment": EXPERIMENT}
    base.update(tables)
    sections = {"plant": f'[plant]\ntransfer_function = "{DELAYED}"\n',
                "controller": "[controller]\nkp = 1.0\nki = 0.1\nkd = 0.5\n",
                "experiment": "[experiment]\nduration = 40.0\nsample_time = 0.02\n"}
    changed = toml_text.split("]")[0][1:]
    sections[changed] = toml_text
    expected = cli_message(tmp_path, "".join(sections.values()))
    with pytest.raises(ValueError) as error:
        uslc.tune(DELAYED, **base)
    assert str(error.value) == "uslc.tune: " + expected


def test_other_input_errors():
    with pytest.raises(ValueError, match=r"uslc.tune: \[controller\]: missing"):
        uslc.tune(DELAYED, experiment=EXPERIMENT)
    with pytest.raises(ValueError, match="transfer_function"):
        uslc.tune("1/(s+", experiment=EXPERIMENT, controller=CONTROLLER)
    with pytest.raises(ValueError, match="must be strictly proper"):
        uslc.tune("s/(s+1)", experiment=EXPERIMENT, controller=CONTROLLER)
    with pytest.raises(ValueError, match=r"\[controller\] kp: a object cannot be a case value"):
        uslc.tune(DELAYED, experiment=EXPERIMENT, controller={"kp": object(), "ki": 0, "kd": 0})
    with pytest.raises(ValueError, match="method: unknown method 'gradient'"):
        uslc.tune(DELAYED, experiment=EXPERIMENT, controller=CONTROLLER, method="gradient")
    with pytest.raises(ValueError, match="file not found: no/such-policy.json"):
        uslc.tune(DELAYED, experiment=EXPERIMENT, controller=CONTROLLER, policy="no/such-policy.json")
    with pytest.raises(ValueError, match="cannot read the case file|file not found"):
        uslc.Case.from_toml("no-such-case.toml")
    with pytest.raises(ValueError, match="TOML syntax error"):
        uslc.Case.from_toml("[plant\n")


def test_a_broken_policy_file_is_a_uslc_error(tmp_path):
    broken = tmp_path / "policy.json"
    broken.write_text('{"format": "nothing"}')
    with pytest.raises(uslc.Error, match="policy.json"):
        uslc.tune(DELAYED, experiment=EXPERIMENT, controller=CONTROLLER, policy=broken)
    with pytest.raises(uslc.Error):
        uslc.Policy(broken)
    assert issubclass(uslc.Error, Exception) and not issubclass(uslc.Error, ValueError)


LONG = dict(experiment={"duration": 40.0, "sample_time": 0.002}, controller=CONTROLLER,
            learning={"cycles": 400, "threshold": 0.0, "stop_at_target": False}, method="random")


def test_the_gil_is_released_while_tuning():
    progress = {"count": 0}
    stop = threading.Event()

    def count():
        while not stop.is_set():
            progress["count"] += 1

    worker = threading.Thread(target=count)
    worker.start()
    cycles = []
    try:
        time.sleep(0.2)  # the worker alone: its rate
        rate = progress["count"] / 0.2
        before = progress["count"]
        start = time.perf_counter()
        uslc.tune(DELAYED, experiment={"duration": 40.0, "sample_time": 0.005}, controller=CONTROLLER,
                  learning={"cycles": 10, "threshold": 0.0, "stop_at_target": False},
                  method="random", on_cycle=lambda r: cycles.append(r["cycle"]))
        elapsed = time.perf_counter() - start
        during = progress["count"] - before
    finally:
        stop.set()
        worker.join()
    assert len(cycles) == 10
    # Held, the GIL would let the worker run a switch interval (5 ms) at most around the call;
    # released, it runs while the tune does (at a fraction of its rate on a busy machine).
    assert elapsed > 0.2, elapsed
    assert during > 0.05 * rate, (during, rate, elapsed)


def test_tunes_in_threads_at_once_give_the_sequential_result(cli_result):
    results = [None, None]

    def run(k):
        results[k] = uslc.tune(DELAYED, experiment=EXPERIMENT, controller=CONTROLLER,
                               learning=LEARNING).json

    threads = [threading.Thread(target=run, args=(k,)) for k in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert results[0] == cli_result and results[1] == cli_result


def test_ctrl_c_stops_a_tune_between_experiments():
    cycles = []
    started = threading.Event()

    def interrupt_when_running():
        started.wait(10)
        time.sleep(0.2)
        _thread.interrupt_main()  # as a SIGINT would

    threading.Thread(target=interrupt_when_running, daemon=True).start()

    def on_cycle(record):
        cycles.append(record["cycle"])
        started.set()

    start = time.perf_counter()
    try:
        with pytest.raises(KeyboardInterrupt):
            uslc.tune(DELAYED, on_cycle=on_cycle, **LONG)
    finally:
        try:  # an interrupt that arrived after a tune that had ended is no test failure of its own
            time.sleep(0.5)
        except KeyboardInterrupt:
            pytest.fail("the tune ended before the interrupt")
    assert 0 < len(cycles) < 400
    assert time.perf_counter() - start < 30


def test_policy_predicts_one_row_or_a_batch():
    policy = uslc.Policy()
    assert len(policy.feature_names) == uslc._core.feature_count == 17
    update, status = policy.predict(np.zeros(17))
    assert update.shape == (3,) and status in ("ok", "limited")
    rows = np.tile(np.linspace(-1, 1, 17), (5, 1))
    batch, statuses = policy.predict(rows)
    assert batch.shape == (5, 3) and len(statuses) == 5
    np.testing.assert_array_equal(batch[0], policy.predict(rows[0])[0])
    _, status = policy.predict(np.full(17, np.nan))
    assert status == "invalid_input"
    with pytest.raises(ValueError, match="expected 17 features"):
        policy.predict(np.zeros(3))
