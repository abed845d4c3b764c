#!/usr/bin/python3
"""Peer timing for `uslc bench sim`: scipy.signal.lsim on the closed loops uslc built.

Reads {"repeats", "systems": [{"a", "b", "c", "d", "t", "amplitude"}, ...]} as JSON on
stdin; prints {"systems": [{"median_us", "y"}, ...]} on stdout. Only the lsim call is timed.
"""
import json
import sys
import time

import numpy as np
import scipy.signal as sg


def simulate(req, repeats):
    a = np.array(req["a"], dtype=float)
    b = np.array(req["b"], dtype=float).reshape(-1, 1)
    c = np.array(req["c"], dtype=float).reshape(1, -1)
    d = np.array(req["d"], dtype=float).reshape(1, 1)
    t = np.array(req["t"], dtype=float)
    u = np.full_like(t, float(req["amplitude"]))
    system = sg.StateSpace(a, b, c, d)
    times = []
    y = None
    for _ in range(repeats):
        start = time.perf_counter()
        _, y, _ = sg.lsim(system, u, t)
        times.append(time.perf_counter() - start)
    return {"median_us": float(np.median(times)) * 1e6, "y": [float(v) for v in y]}


def main():
    req = json.load(sys.stdin)
    repeats = int(req.get("repeats", 5))
    json.dump({"systems": [simulate(s, repeats) for s in req["systems"]]}, sys.stdout)


if __name__ == "__main__":
    main()
