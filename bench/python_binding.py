#!/usr/bin/env python3
"""The Python binding's overhead on a step experiment of 10,000 samples: uslc.step against the
same C++ call (parse, simulate, evaluate, indicators as JSON) timed in C++ in the same process
(docs/BENCHMARKS.md). Median of interleaved rounds, so both see the same machine load.

    PYTHONPATH=build/python /usr/bin/python3 bench/python_binding.py [--rounds 20] [--repeats 20]
        [--json] [--write-doc docs/BENCHMARKS.md]

--write-doc replaces the block between the markers below in that file (or appends it): the
section scripts/benchmarks keeps when it rewrites the rest.
"""

import argparse
import datetime
import json
import os
import statistics
import subprocess
import time

import uslc
from uslc import _core

PLANT, PID, DURATION, TS = "8/(s^2+0.878*s+21.5)", (90.0, 3.0, 1.0, 100.0), 9.999, 0.001
BEGIN, END = "<!-- python binding: begin -->", "<!-- python binding: end -->"


def section(result):
    load = os.getloadavg()
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True, check=False).stdout.strip()
    date = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    return "\n".join([
        BEGIN,
        "## The Python binding's overhead (`bench/python_binding.py`)",
        "",
        f"Written by `bench/python_binding.py --write-doc` ({date}, commit {commit}, load average "
        f"{load[0]:.2f} on {os.cpu_count()} cpus{': a shared, busy machine' if load[0] > 1 else ''}).",
        "",
        f"`uslc.step` of G1 under (90, 3, 1, 100), {result['samples']} samples at 1 ms, against the",
        "same C++ call (parse, simulate, evaluate, indicators as JSON) timed in C++ in the same",
        f"process; medians of {result['calls']} calls each, in interleaved rounds. The binding adds",
        "the keyword handling, the indicators as a dict and the arrays handed to numpy (no copy):",
        "20 to 40 us a call; on a loaded machine the ratio moves by a few points between runs.",
        "",
        "| samples | C++ [ms] | uslc.step [ms] | overhead | target |",
        "|---|---|---|---|---|",
        f"| {result['samples']} | {1e3 * result['cpp_median_s']:.3f} | {1e3 * result['python_median_s']:.3f} "
        f"| {result['overhead_percent']:.1f} % | <= 10 %: {'met' if result['overhead_percent'] <= 10 else 'missed'} |",
        END,
    ])


def write_doc(path, text):
    old = open(path).read() if os.path.exists(path) else ""
    if BEGIN in old and END in old:
        new = old[:old.index(BEGIN)] + text + old[old.index(END) + len(END):]
    elif "<!-- bench tuning: begin -->" in old:  # before the tuning section, as scripts/benchmarks orders them
        at = old.index("<!-- bench tuning: begin -->")
        new = old[:at] + text + "\n\n" + old[at:]
    else:
        new = old.rstrip("\n") + "\n\n" + text + "\n"
    with open(path + ".tmp", "w") as f:
        f.write(new)
    os.replace(path + ".tmp", path)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=20)
    parser.add_argument("--repeats", type=int, default=20, help="calls per round and side")
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--write-doc", metavar="FILE", help="write the section into FILE")
    args = parser.parse_args()

    arguments = (PLANT, PID, DURATION, TS, "continuous", 1.0, 0.02, False)
    samples = len(uslc.step(PLANT, PID, duration=DURATION, ts=TS).t)
    python, cpp = [], []
    for _ in range(args.rounds):
        cpp.extend(_core.time_step_in_cpp(*arguments, args.repeats))
        for _ in range(args.repeats):
            start = time.perf_counter()
            uslc.step(PLANT, PID, duration=DURATION, ts=TS)
            python.append(time.perf_counter() - start)
    result = {
        "samples": samples,
        "calls": len(python),
        "cpp_median_s": statistics.median(cpp),
        "python_median_s": statistics.median(python),
    }
    result["overhead_percent"] = 100.0 * (result["python_median_s"] / result["cpp_median_s"] - 1.0)
    if args.write_doc:
        write_doc(args.write_doc, section(result))
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print(f"step of {samples} samples, {len(python)} calls each: C++ "
              f"{1e3 * result['cpp_median_s']:.3f} ms, uslc.step {1e3 * result['python_median_s']:.3f} ms "
              f"(median): binding overhead {result['overhead_percent']:.1f} %")


if __name__ == "__main__":
    main()
