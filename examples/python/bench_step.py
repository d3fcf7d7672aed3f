"""The overhead of one ``Controller.step`` call from Python on top of the Rust step.

For each state (nominal: at rest on the reference; constrained: the reference 5 cm inside a
sphere the tool touches, so the barrier row is active), interleaved rounds of
  * ``python``: ``repeat`` calls of ``Controller.step`` from a Python loop (numpy inputs, the
    output dict built), and
  * ``rust``: the same number of steps of the same inputs in a Rust loop
    (``Controller._rust_step_ns``, timed in Rust),
each on its own controller; the overhead is the difference of the per-call medians over the
rounds. Run from the repository root after ``pip install .``:

    python examples/python/bench_step.py [--rounds 30] [--repeat 2000]
"""

import argparse
import math
import platform
import statistics
import time

import numpy as np

import safeteach

Q0 = np.array([0.0, -math.pi / 4, 0.0, -3 * math.pi / 4, 0.0, math.pi / 2])


def states(model):
    p, r = model.pose(Q0)
    z = np.zeros(6)
    nominal = ([], (p, r))
    # The tool 5 mm outside a 5 cm sphere, the reference 5 cm into it: the barrier row is active.
    c = p + np.array([0.0, 0.055, 0.0])
    touching = ([{"shape": "sphere", "center": c.tolist(), "radius": 0.05}], (p + [0.0, 0.05, 0.0], r))
    return {"nominal": nominal, "constrained": touching}, z


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--rounds", type=int, default=30)
    ap.add_argument("--repeat", type=int, default=2000)
    args = ap.parse_args()
    model = safeteach.Model.builtin("panda6")
    cases, z = states(model)
    print(f"python {platform.python_version()}, numpy {np.__version__}, safeteach {safeteach.__version__}, {platform.processor() or platform.machine()}")
    print("| state | status | Python call (µs) | Rust step (µs) | overhead (µs) |")
    print("|---|---|---:|---:|---:|")
    for name, (obstacles, ref) in cases.items():
        cp = safeteach.Controller(model, {}, obstacles=obstacles)
        cr = safeteach.Controller(model, {}, obstacles=obstacles)
        status = cp.step(0.0, Q0, z, z, reference=ref)["status"]
        py_ns, rust_ns = [], []
        for _ in range(args.rounds):
            t0 = time.perf_counter_ns()
            for k in range(args.repeat):
                cp.step(k * 1e-3, Q0, z, z, reference=ref)
            py_ns.append((time.perf_counter_ns() - t0) / args.repeat)
            rust_ns.append(cr._rust_step_ns(0.0, Q0, z, z, ref, args.repeat))
        py_med, rust_med = statistics.median(py_ns), statistics.median(rust_ns)
        print(f"| {name} | {status} | {py_med / 1e3:.2f} | {rust_med / 1e3:.2f} | {(py_med - rust_med) / 1e3:.2f} |")


if __name__ == "__main__":
    main()
