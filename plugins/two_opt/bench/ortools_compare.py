"""One-off comparison of the `2opt` ordering plugin with OR-Tools' guided local search
(the paper's setting: 5 s per layer), on instances written by
`cargo run --release --example ordering_bench -- --dump DIR`.

Not part of the tests (OR-Tools is optional). Usage, in a virtual environment with
`pip install ortools`:  python ortools_compare.py DIR/instance*.json [--seconds 5]

Model: one node per curve endpoint plus the start (depot). The two endpoints of a curve
are joined at cost 0 and every other move costs its length plus a large constant, so a
tour that does not print each curve in one go is never competitive; returning to the depot
is free (the path is open). Travel is then measured exactly on the decoded order.
"""
import json
import math
import sys
import time

from ortools.constraint_solver import pywrapcp, routing_enums_pb2


def solve(path, seconds):
    data = json.load(open(path))
    start = data["start"]
    ends = [(c[0], c[-1]) for c in data["curves"]]
    n = len(ends)
    points = [start] + [p for e in ends for p in e]
    big = 10**8  # micrometres, far above any travel of a 100 mm plate layer
    size = len(points)
    matrix = []
    for i in range(size):
        row = []
        for j in range(size):
            if j == 0 or i == j:
                row.append(0)
            elif i > 0 and (i - 1) // 2 == (j - 1) // 2:
                row.append(0)
            else:
                d = math.dist(points[i], points[j])
                row.append(int(round(d * 1000)) + big)
        matrix.append(row)
    manager = pywrapcp.RoutingIndexManager(size, 1, 0)
    routing = pywrapcp.RoutingModel(manager)
    transit = routing.RegisterTransitMatrix(matrix)
    routing.SetArcCostEvaluatorOfAllVehicles(transit)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    )
    params.time_limit.FromMilliseconds(int(seconds * 1000))
    began = time.time()
    solution = routing.SolveWithParameters(params)
    elapsed = time.time() - began
    index = routing.Start(0)
    visits = []
    while not routing.IsEnd(index):
        node = manager.IndexToNode(index)
        if node:
            visits.append(node - 1)
        index = solution.Value(routing.NextVar(index))
    travel, at, k, broken = 0.0, start, 0, 0
    while k < len(visits):
        c, side = divmod(visits[k], 2)
        if k + 1 < len(visits) and visits[k + 1] // 2 == c:
            k += 2
        else:
            broken += 1
            k += 1
            continue
        travel += math.dist(at, ends[c][side])
        at = ends[c][1 - side]
    return n, travel, elapsed, broken


def main():
    args = sys.argv[1:]
    seconds = 5.0
    if "--seconds" in args:
        i = args.index("--seconds")
        seconds = float(args[i + 1])
        del args[i : i + 2]
    for path in args:
        n, travel, elapsed, broken = solve(path, seconds)
        print(f"{path}: {n} curves, OR-Tools GLS travel {travel:.1f} mm in {elapsed:.1f} s"
              + (f" ({broken} curves split: invalid)" if broken else ""))


if __name__ == "__main__":
    main()
