"""Our QP against DAQP on the controller's own instances (step/panda7/four_by_four).

The instances are those that `crates/safeteach/examples/dump_qp.rs` records in a closed loop
of the `step/panda7/four_by_four` case (seven joints, four obstacles x four bodies, every limit
row): stage A, the paper's projection in u (6 variables, 4 rows), and stage B, the limits'
projection in y = L^-1 dtau (7 variables, 44 rows, k = 0). Each is

    min 0.5 |x - k|^2   s.t.   A x <= b,

given to DAQP as H = I, f = -k, bupper = b, blower = -1e30 (DAQP's "no bound"), sense = 0 (plain
inequalities), default settings, from a cold start (no primal or dual start).

Checked: DAQP's exit flag agrees with our status (1, optimal, for our Solved; -1, infeasible,
for our Infeasible), and for solved instances the solutions agree to

    |x_daqp - x_ours|_inf <= TOL * (1 + |k|_inf + |b|_inf),   TOL = 1e-6,

the scale of DAQP's default primal feasibility tolerance (primal_tol = 1e-6; ours accepts
2^12 eps relative, so the difference is DAQP's); the largest difference seen is printed.

Timed: DAQP's own solve time (info["solve_time"], measured in C around its solve, without the
Python call) and its solve + setup time (setup_time: the factorisation of H and the transform
of A, work that our solver does inside its solve), each instance solved REPS times in a row
(hot), the median per instance; then the median and p99 over the instances, next to ours (the
JSON holds our median per instance, timed the same way in Rust).

Rerun (from the repository root):

    python3 -m venv .venv-daqp && .venv-daqp/bin/pip install daqp numpy
    cargo run --release -p safeteach --example dump_qp -- out/qp_four_by_four.json
    .venv-daqp/bin/python tools/bench/daqp_compare.py out/qp_four_by_four.json
"""

import json
import sys
from importlib.metadata import version

import daqp
import numpy as np

TOL = 1e-6
REPS = 201
PASSES = 101
INF = 1e30


def pct(v, p):
    """The p-quantile of v (nearest rank, as the Rust side)."""
    v = sorted(v)
    return v[int(round((len(v) - 1) * p))]


def problem(inst):
    k = np.array(inst["k"], dtype=np.float64)
    n = k.size
    a = np.array(inst["A"], dtype=np.float64).reshape(-1, n)
    b = np.array(inst["b"], dtype=np.float64)
    return (
        np.eye(n),
        -k,
        np.ascontiguousarray(a),
        b,
        np.full(b.size, -INF),
        np.zeros(b.size, dtype=np.intc),
    )


def stage(name, insts):
    probs = [problem(i) for i in insts]
    # Agreement.
    worst, bad, flags = 0.0, [], {}
    for inst, p in zip(insts, probs):
        x, _, exitflag, _ = daqp.solve(*p)
        flags[exitflag] = flags.get(exitflag, 0) + 1
        ours = inst["status"]
        if ours == "Solved":
            if exitflag != 1:
                bad.append((inst["step"], ours, exitflag))
                continue
            scale = 1.0 + np.abs(p[1]).max() + np.abs(p[3]).max()
            diff = np.abs(np.asarray(x) - np.array(inst["u"])).max() / scale
            worst = max(worst, diff)
            if diff > TOL:
                bad.append((inst["step"], ours, exitflag, diff))
        elif ours == "Infeasible" and exitflag != -1:
            bad.append((inst["step"], ours, exitflag))
    # Hot: each instance REPS times in a row, DAQP's own timers.
    solve, total = [], []
    for p in probs:
        s, t = [], []
        for _ in range(REPS):
            _, _, _, info = daqp.solve(*p)
            s.append(info["solve_time"])
            t.append(info["solve_time"] + info["setup_time"])
        solve.append(pct(s, 0.5) * 1e9)
        total.append(pct(t, 0.5) * 1e9)
    # Sweep: every instance once per pass, in the loop's order.
    per = [[] for _ in probs]
    for _ in range(PASSES):
        for j, p in enumerate(probs):
            _, _, _, info = daqp.solve(*p)
            per[j].append(info["solve_time"] * 1e9)
    sweep = [pct(v, 0.5) for v in per]
    hot = [i["ours_hot_ns"] for i in insts]
    ours_sweep = [i["ours_sweep_ns"] for i in insts]
    print(f"\n{name}: {len(insts)} instances, DAQP exit flags {flags}")
    print(f"  agreement: largest scaled |x_daqp - x_ours| {worst:.2e} (tol {TOL:g}); "
          f"{len(bad)} disagreements {bad[:5]}")
    rows = [
        ("ours, cold solve (hot loop)", hot),
        ("DAQP solve_time (hot loop)", solve),
        ("DAQP solve+setup (hot loop)", total),
        ("ours, cold solve (sweep)", ours_sweep),
        ("DAQP solve_time (sweep)", sweep),
    ]
    print(f"  {'':32s} {'median ns':>10s} {'p99 ns':>10s}")
    for label, v in rows:
        print(f"  {label:32s} {pct(v, 0.5):10.0f} {pct(v, 0.99):10.0f}")
    ratio = [o / d for o, d in zip(hot, solve)]
    print(f"  ours / DAQP solve_time per instance (hot): median {pct(ratio, 0.5):.2f}, "
          f"p99 {pct(ratio, 0.99):.2f}, worst {max(ratio):.2f}; "
          f"ours slower on {sum(r > 1 for r in ratio)} of {len(ratio)}")
    return {label: (pct(v, 0.5), pct(v, 0.99)) for label, v in rows}


def main():
    path = sys.argv[1] if len(sys.argv) > 1 else "out/qp_four_by_four.json"
    with open(path) as fh:
        data = json.load(fh)
    print(f"{data['case']}: {data['steps']} steps; daqp {version('daqp')}, numpy {np.__version__}")
    for key, name in (("A", "stage A (6 variables)"), ("B", "stage B (7 variables)")):
        insts = data[key]
        stage(name, insts)
        solved = [i for i in insts if i["status"] == "Solved"]
        if 0 < len(solved) < len(insts):
            stage(name + ", solved instances only", solved)
            stage(name + ", infeasible instances only",
                  [i for i in insts if i["status"] != "Solved"])


if __name__ == "__main__":
    main()
