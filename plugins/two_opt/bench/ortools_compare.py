"""One-off comparison of the `2opt` ordering plugin with OR-Tools' guided local search
(the paper's setting: 5 s per layer), on instances written by
`cargo run --release --example ordering_bench -- --dump DIR`.

Not part of the tests (OR-Tools is optional). Usage, in a virtual environment with
`pip install ortools`:
  python ortools_compare.py DIR/instance*.json [--seconds 5] [--model disjunction|pairs]

Model (default, `--model disjunction`): one node per curve and direction plus the start
(depot); the two nodes of a curve form a disjunction (exactly one is visited, skipping both
costs a huge penalty); the move from node i to node j costs the distance from the exit of i
to the entry of j, and returning to the depot is free (the path is open). `--model pairs`:
one node per endpoint, the two endpoints of a curve joined at cost 0 and every other move
costing its length plus a large constant. Travel is measured exactly on the decoded order.
"""
import json
import math
import sys
import time

from ortools.constraint_solver import pywrapcp, routing_enums_pb2


def solve(path, seconds, model):
    data = json.load(open(path))
    start = data["start"]
    ends = [(c[0], c[-1]) for c in data["curves"]]
    n = len(ends)
    size = 2 * n + 1
    # Node 1 + 2c + r: curve c entered at endpoint r (r = 1: reversed).
    def entry(node):
        c, r = divmod(node - 1, 2)
        return ends[c][r]

    def exit_(node):
        c, r = divmod(node - 1, 2)
        return ends[c][1 - r]

    big = 10**8  # micrometres, far above any travel of a 100 mm plate layer
    matrix = []
    for i in range(size):
        row = []
        for j in range(size):
            if j == 0 or i == j:
                row.append(0)
                continue
            if model == "pairs":
                # Node 1 + 2c + r is endpoint r of curve c.
                if i > 0 and (i - 1) // 2 == (j - 1) // 2:
                    row.append(0)
                    continue
                a = start if i == 0 else ends[(i - 1) // 2][(i - 1) % 2]
                b = ends[(j - 1) // 2][(j - 1) % 2]
                row.append(int(round(math.dist(a, b) * 1000)) + big)
            else:
                a = start if i == 0 else exit_(i)
                row.append(int(round(math.dist(a, entry(j)) * 1000)))
        matrix.append(row)
    manager = pywrapcp.RoutingIndexManager(size, 1, 0)
    routing = pywrapcp.RoutingModel(manager)
    transit = routing.RegisterTransitMatrix(matrix)
    routing.SetArcCostEvaluatorOfAllVehicles(transit)
    if model != "pairs":
        for c in range(n):
            nodes = [manager.NodeToIndex(1 + 2 * c), manager.NodeToIndex(2 + 2 * c)]
            routing.AddDisjunction(nodes, big, 1)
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
            travel += math.dist(at, entry(node))
            at = exit_(node)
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
    for path in args:
        n, travel, elapsed, invalid = solve(path, seconds, model)
        print(f"{path}: {n} curves, OR-Tools GLS ({model}) travel {travel:.1f} mm"
              f" in {elapsed:.1f} s" + (f" ({invalid} curves missed: invalid)" if invalid else ""))


if __name__ == "__main__":
    main()
