#!/usr/bin/env python3
"""Tunes the PID of a delayed process exp(-2s)/(10s+1) with uslc, then plots the first and the
learned step responses and the cost per experiment when matplotlib is there (docs/PYTHON.md).

    PYTHONPATH=build/python /usr/bin/python3 examples/tune.py [--plot tune.png] [--cycles 40]
"""

import argparse

import uslc


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plot", default="tune.png", help="figure file (needs matplotlib)")
    parser.add_argument("--cycles", type=int, default=40, help="experiments at most")
    args = parser.parse_args()

    result = uslc.tune(
        "exp(-2*s)/(10*s+1)",
        experiment={"duration": 60.0, "sample_time": 0.02},
        controller={"kp": 1.0, "ki": 0.1, "kd": 0.5},
        # The paper's target (a 34 ms rise) is out of reach behind a 2 s dead time: ask for
        # 95 % of the step by 6 s, all of it by 8 s, at most 2 % overshoot.
        target={"overshoot": 0.02, "error": 0.01, "rise_time": 8.0, "settling_time": 6.0},
        learning={"cycles": args.cycles},
    )
    print(f"initial {tuple(result.initial_gains)}  J = {result.initial_cost:.4g}")
    print(f"learned {tuple(result.gains)}  J = {result.cost:.4g}")
    standard = result.best["indicators"]["standard"]
    print(f"after {result.experiments} experiments ({result.stop_reason}): overshoot "
          f"{standard['overshoot']:.3g} %, rise time {standard['rise_time']:.3g} s, "
          f"settling time {standard['settling_time']:.3g} s")

    try:
        import matplotlib
    except ImportError:
        print("matplotlib is not installed: no figure")
        return
    matplotlib.use("Agg")  # a file, no display needed
    import matplotlib.pyplot as plt

    first, learned = result.responses[0], result.learned_response
    figure, (top, bottom) = plt.subplots(2, 1, figsize=(7, 6))
    top.plot(first["t"], first["y"], color="#9fb6cd", label="initial gains")
    top.plot(learned["t"], learned["y"], color="#d62728", lw=2, label="learned gains")
    top.set(xlabel="t [s]", ylabel="y", title="exp(-2s)/(10s+1): step responses")
    top.legend()
    bottom.semilogy([c["cycle"] for c in result.history], [c["best_cost"] for c in result.history])
    bottom.set(xlabel="experiment", ylabel="best J so far")
    figure.tight_layout()
    figure.savefig(args.plot, dpi=100)
    print(f"figure: {args.plot}")


if __name__ == "__main__":
    main()
