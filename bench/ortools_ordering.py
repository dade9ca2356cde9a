"""Reference solutions of the toolpath ordering problem (METHOD.md §7) by OR-Tools' guided
local search, the paper's setting (5 s per layer), to compare with the `2opt` plugin.

Not run by the tests (OR-Tools is optional). Instances come from real designs:
  cargo run --release --example ordering_instances -- DESIGN_DIR... --dump OUT
(or synthetic ones: cargo run --release --example ordering_bench -- --dump OUT).
Then, in a virtual environment with `pip install ortools`:
  python bench/ortools_ordering.py OUT/*.json [--seconds 5] [--model disjunction|pairs]
It prints one row per instance: curves, OR-Tools travel (mm), solve time.

The problem: an open path from the start point through every curve once; a curve is entered
at one endpoint and left at the other, in either direction; only the pen-up travel between
curves counts. Each instance file holds {"start": [x, y], "curves": [[first, ..., last], ...]}
(only a curve's first and last points matter).

Models of the curve reversal:
- `disjunction` (default): one routing node per curve *orientation* (node 1 + 2c: curve c
  entered at its first point, node 2 + 2c: entered at its last point) plus node 0, the start
  (the depot). The two nodes of a curve form a disjunction of cardinality 1 with a penalty far
  above any travel, so exactly one orientation is visited. The arc i -> j costs the distance
  from the exit of i to the entry of j; arcs into the depot cost 0, which makes the closed
  routing tour an open path from the start.
- `pairs`: one node per endpoint; the two endpoints of a curve are joined at cost 0 and every
  other arc costs its length plus a large constant, so an optimal tour takes every curve's
  zero link (n + 1 "expensive" arcs are unavoidable); a tour that does not is reported as
  invalid.
Costs are integers in micrometres (OR-Tools needs integer arcs); the travel printed is
recomputed exactly in floating point from the decoded order.
"""
import json
import math
import sys
import time

from ortools.constraint_solver import pywrapcp, routing_enums_pb2

# Micrometres; far above the travel of any layer of a 100–200 mm plate.
BIG = 10**9


def build_matrix(start, ends, model):
    """Integer arc costs (µm) between the 2n + 1 nodes of `model`."""
    n = len(ends)
    size = 2 * n + 1

    def point(node, exit_side):
        # Node 1 + 2c + r: curve c, r = 1 when entered at its last point. With
        # exit_side, the endpoint it is left from; otherwise the one it is entered at.
        c, r = divmod(node - 1, 2)
        return ends[c][1 - r] if exit_side else ends[c][r]

    matrix = [[0] * size for _ in range(size)]
    for i in range(size):
        row = matrix[i]
        for j in range(1, size):
            if i == j:
                continue
            if model == "pairs":
                # Node 1 + 2c + r is endpoint r of curve c.
                if i > 0 and (i - 1) // 2 == (j - 1) // 2:
                    continue  # the curve itself: free
                a = start if i == 0 else point(i, False)
                row[j] = int(round(math.dist(a, point(j, False)) * 1000)) + BIG
            else:
                a = start if i == 0 else point(i, True)
                row[j] = int(round(math.dist(a, point(j, False)) * 1000))
    return matrix


def solve(path, seconds, model):
    data = json.load(open(path))
    start = data["start"]
    ends = [(c[0], c[-1]) for c in data["curves"]]
    n = len(ends)
    if n == 0:
        return 0, 0.0, 0.0, 0
    size = 2 * n + 1
    matrix = build_matrix(start, ends, model)
    manager = pywrapcp.RoutingIndexManager(size, 1, 0)
    routing = pywrapcp.RoutingModel(manager)
    transit = routing.RegisterTransitMatrix(matrix)
    routing.SetArcCostEvaluatorOfAllVehicles(transit)
    if model != "pairs":
        for c in range(n):
            nodes = [manager.NodeToIndex(1 + 2 * c), manager.NodeToIndex(2 + 2 * c)]
            routing.AddDisjunction(nodes, BIG, 1)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    )
    params.time_limit.FromMilliseconds(int(seconds * 1000))
    began = time.time()
    solution = routing.SolveWithParameters(params)
    elapsed = time.time() - began
    if solution is None:
        return n, math.inf, elapsed, n
    index = routing.Start(0)
    visits = []
    while not routing.IsEnd(index):
        node = manager.IndexToNode(index)
        if node:
            visits.append(node)
        index = solution.Value(routing.NextVar(index))
    travel, at, invalid = 0.0, start, 0
    if model == "pairs":
        k = 0
        while k < len(visits):
            c, side = divmod(visits[k] - 1, 2)
            if k + 1 < len(visits) and (visits[k + 1] - 1) // 2 == c:
                travel += math.dist(at, ends[c][side])
                at = ends[c][1 - side]
                k += 2
            else:
                invalid += 1
                k += 1
    else:
        for node in visits:
            c, r = divmod(node - 1, 2)
            travel += math.dist(at, ends[c][r])
            at = ends[c][1 - r]
        invalid = n - len(visits)
    return n, travel, elapsed, invalid


def main():
    args = sys.argv[1:]
    seconds = 5.0
    model = "disjunction"
    if "--model" in args:
        i = args.index("--model")
        model = args[i + 1]
        del args[i : i + 2]
    if "--seconds" in args:
        i = args.index("--seconds")
        seconds = float(args[i + 1])
        del args[i : i + 2]
    if not args:
        sys.exit(__doc__)
    print(f"{'instance':<40} {'curves':>6} {'OR-Tools mm':>12} {'s':>6}")
    total = 0.0
    for path in args:
        n, travel, elapsed, invalid = solve(path, seconds, model)
        total += travel
        note = f"  ({invalid} curves missed: invalid)" if invalid else ""
        print(f"{path:<40} {n:>6} {travel:>12.1f} {elapsed:>6.1f}{note}", flush=True)
    print(f"{'sum':<40} {'':>6} {total:>12.1f}")


if __name__ == "__main__":
    main()
