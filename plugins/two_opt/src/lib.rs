//! The `2opt` ordering plugin, the default (METHOD.md §7): starts from the greedy nearest
//! endpoint order and improves it by local search, then by iterated local search until its
//! kick count or time budget runs out; it never returns a tour longer than the greedy one.
//!
//! The tour is an open path from the start point through every curve, each curve entered at
//! one endpoint and left at the other; only the pen-up travel between curves counts.
//! Moves:
//! - 2-opt: reverse a run of curves and flip each of them (also a single curve, or the
//!   tail); the travel inside the run is unchanged, so only the two boundary moves change;
//! - Or-opt: move a run of 1–3 curves, or the whole tail of the tour, elsewhere, in either
//!   direction.
//!
//! Candidates come from neighbour lists (the k nearest endpoints of each endpoint), so a
//! pass costs O(n·k) evaluations and thousands of curves stay fast. After the local optimum,
//! random local double-bridge kicks (swap two short adjacent runs) followed by local repair
//! are kept when they do not lengthen the tour. Randomness comes from the seed only: the
//! result is a deterministic function of the input, the options and the seed unless the time
//! budget cuts the search short.
//!
//! Options: `time_budget_ms` (default 180: a safety limit on the time per layer), `kicks`
//! (default 2000: few enough that a layer of a few hundred curves, a 100 mm plate's, finishes
//! them well inside the budget, so the default result is deterministic), `neighbors` (k,
//! default 10).

use std::collections::VecDeque;
use std::time::{Duration, Instant};

use shrink_morph_greedy::{dist, greedy_ordering, request_endpoints, travel_mm, EndpointGrid};
use shrink_morph_plugin_api::{Options, Ordering, OrderingRequest, PluginError};

shrink_morph_plugin_api::ordering_plugin! {
    name: "2opt",
    version: "0.1.0",
    description: "greedy start improved by 2-opt and Or-opt moves with curve reversal; options time_budget_ms, kicks, neighbors",
    order: order,
}

/// Option keys the plugin accepts.
pub const OPTION_KEYS: &[&str] = &["time_budget_ms", "kicks", "neighbors"];

/// Settings of the search.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Settings {
    /// Wall-time limit of the whole search.
    pub time_budget: Duration,
    /// Number of double-bridge kicks.
    pub kicks: u64,
    /// Length of each endpoint's neighbour list.
    pub neighbors: usize,
    /// Seed of the kick positions.
    pub seed: u64,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            time_budget: Duration::from_millis(180),
            kicks: 2000,
            neighbors: 10,
            seed: 0,
        }
    }
}

/// The plugin entry point: parses the options and runs [`improve`] on the greedy order.
pub fn order(request: &OrderingRequest<'_>) -> Result<Ordering, PluginError> {
    let options = Options::parse(request.options, OPTION_KEYS)?;
    let mut settings = Settings {
        seed: request.seed,
        ..Settings::default()
    };
    if let Some(ms) = options.u64("time_budget_ms")? {
        settings.time_budget = Duration::from_millis(ms);
    }
    if let Some(kicks) = options.u64("kicks")? {
        settings.kicks = kicks;
    }
    if let Some(k) = options.u64("neighbors")? {
        if !(1..=64).contains(&k) {
            return Err(PluginError::InvalidRequest(format!(
                "option neighbors={k}: expected 1 to 64"
            )));
        }
        settings.neighbors = k as usize;
    }
    let endpoints = request_endpoints(request)?;
    let start = greedy_ordering(&endpoints, request.start);
    Ok(improve(&endpoints, request.start, &start, &settings))
}

/// Improves `initial` (a valid ordering of the curves with these endpoints); the result is
/// never longer than `initial`.
pub fn improve(
    endpoints: &[[[f64; 2]; 2]],
    start: [f64; 2],
    initial: &Ordering,
    settings: &Settings,
) -> Ordering {
    let began = Instant::now();
    let deadline = began + settings.time_budget;
    let n = endpoints.len();
    if n < 2 {
        // One curve: only its direction matters.
        let mut best = initial.clone();
        if n == 1 && dist(start, endpoints[0][1]) < dist(start, endpoints[0][0]) {
            best.reversed[0] = true;
        } else if n == 1 {
            best.reversed[0] = false;
        }
        return best;
    }
    let mut search = Search::new(endpoints, start, initial, settings.neighbors);
    let mut queue = WorkQueue::new(n);
    for &c in &initial.order {
        queue.push(c);
    }
    search.local_search(&mut queue, deadline);

    let kicks = settings.kicks;
    if n >= 3 {
        let mut rng = SplitMix64(settings.seed ^ 0x9e37_79b9_7f4a_7c15);
        let mut best_seq = search.seq.clone();
        let mut best_rev = search.rev.clone();
        let mut best_cost = search.cost;
        for _ in 0..kicks {
            if Instant::now() >= deadline {
                break;
            }
            search.double_bridge(&mut rng, &mut queue);
            search.local_search(&mut queue, deadline);
            if search.cost <= best_cost + 1e-9 {
                if search.cost < best_cost - 1e-9 {
                    best_cost = search.cost;
                }
                best_seq.clone_from(&search.seq);
                best_rev.clone_from(&search.rev);
            } else {
                search.restore(&best_seq, &best_rev, best_cost);
            }
        }
        search.restore(&best_seq, &best_rev, best_cost);
    }

    let result = Ordering {
        order: search.seq.clone(),
        reversed: search.rev.clone(),
    };
    // The costs above are tracked incrementally; compare exactly before trusting them.
    if travel_mm(endpoints, start, &result) <= travel_mm(endpoints, start, initial) {
        result
    } else {
        initial.clone()
    }
}

/// Small deterministic generator for the kicks.
struct SplitMix64(u64);

impl SplitMix64 {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in `0..bound` (bound > 0).
    fn below(&mut self, bound: usize) -> usize {
        (self.next() % bound as u64) as usize
    }
}

/// Curves waiting to be examined, each at most once in the queue.
struct WorkQueue {
    queue: VecDeque<usize>,
    queued: Vec<bool>,
}

impl WorkQueue {
    fn new(n: usize) -> Self {
        WorkQueue {
            queue: VecDeque::with_capacity(n),
            queued: vec![false; n],
        }
    }

    fn push(&mut self, c: usize) {
        if !self.queued[c] {
            self.queued[c] = true;
            self.queue.push_back(c);
        }
    }

    fn pop(&mut self) -> Option<usize> {
        let c = self.queue.pop_front()?;
        self.queued[c] = false;
        Some(c)
    }
}

/// Improvements smaller than this (mm) are ignored, so rounding cannot make moves cycle.
const MIN_GAIN_MM: f64 = 1e-9;

/// The tour being improved: `seq[p]` is the curve at position p, `rev[c]` whether curve c is
/// entered at its last point, `pos[c]` its position; `cost` the current travel.
struct Search<'a> {
    endpoints: &'a [[[f64; 2]; 2]],
    start: [f64; 2],
    /// `k` nearest endpoint ids of each endpoint id (other curves only), nearest first.
    neighbors: Vec<u32>,
    k: usize,
    /// Nearest endpoint ids of the start point.
    start_neighbors: Vec<u32>,
    seq: Vec<usize>,
    rev: Vec<bool>,
    pos: Vec<usize>,
    cost: f64,
}

impl<'a> Search<'a> {
    fn new(
        endpoints: &'a [[[f64; 2]; 2]],
        start: [f64; 2],
        initial: &Ordering,
        k_wanted: usize,
    ) -> Self {
        let n = endpoints.len();
        let grid = EndpointGrid::new(endpoints);
        let k = k_wanted.min(2 * n - 2).max(1);
        let mut neighbors = Vec::with_capacity(2 * n * k);
        for e in 0..2 * n {
            let list = grid.k_nearest(endpoints[e / 2][e % 2], k, e / 2);
            neighbors.extend(list.iter().map(|&x| x as u32));
            // Pad short lists (possible only with duplicate-free tiny inputs) by repetition.
            for _ in list.len()..k {
                neighbors.push(*list.last().unwrap_or(&0) as u32);
            }
        }
        let start_neighbors = grid
            .k_nearest(start, k, usize::MAX)
            .into_iter()
            .map(|x| x as u32)
            .collect();
        let mut pos = vec![0; n];
        for (p, &c) in initial.order.iter().enumerate() {
            pos[c] = p;
        }
        let mut search = Search {
            endpoints,
            start,
            neighbors,
            k,
            start_neighbors,
            seq: initial.order.clone(),
            rev: initial.reversed.clone(),
            pos,
            cost: 0.0,
        };
        search.cost = travel_mm(endpoints, start, initial);
        search
    }

    fn n(&self) -> usize {
        self.seq.len()
    }

    fn point(&self, e: usize) -> [f64; 2] {
        self.endpoints[e / 2][e % 2]
    }

    /// Endpoint id where curve `c` is entered.
    fn entry_id(&self, c: usize) -> usize {
        2 * c + self.rev[c] as usize
    }

    /// Endpoint id where curve `c` is left.
    fn exit_id(&self, c: usize) -> usize {
        2 * c + 1 - self.rev[c] as usize
    }

    fn is_exit(&self, e: usize) -> bool {
        e == self.exit_id(e / 2)
    }

    /// Tail of the travel move into position p: the start or the exit of curve `seq[p-1]`.
    fn a(&self, p: usize) -> [f64; 2] {
        if p == 0 {
            self.start
        } else {
            self.point(self.exit_id(self.seq[p - 1]))
        }
    }

    /// Head of the travel move into position p (p < n): the entry of `seq[p]`.
    fn b(&self, p: usize) -> [f64; 2] {
        self.point(self.entry_id(self.seq[p]))
    }

    fn neighbor_list(&self, e: usize) -> &[u32] {
        &self.neighbors[e * self.k..(e + 1) * self.k]
    }

    /// Change of travel of the 2-opt move reversing positions i..=j.
    fn two_opt_delta(&self, i: usize, j: usize) -> f64 {
        let (a_i, b_i) = (self.a(i), self.b(i));
        let exit_j = self.a(j + 1);
        let mut delta = dist(a_i, exit_j) - dist(a_i, b_i);
        if j + 1 < self.n() {
            let b_next = self.b(j + 1);
            delta += dist(b_i, b_next) - dist(exit_j, b_next);
        }
        delta
    }

    /// Reverses positions i..=j, flipping each curve.
    fn apply_two_opt(&mut self, i: usize, j: usize, delta: f64) {
        self.seq[i..=j].reverse();
        for p in i..=j {
            let c = self.seq[p];
            self.rev[c] = !self.rev[c];
            self.pos[c] = p;
        }
        self.cost += delta;
    }

    /// Looks for an improving 2-opt move removing the travel move into position p; returns
    /// the reversed range.
    fn two_opt_from_edge(&self, p: usize) -> Option<(usize, usize, f64)> {
        let n = self.n();
        let (a, b) = (self.a(p), self.b(p));
        let base = dist(a, b);
        let a_list: &[u32] = if p == 0 {
            &self.start_neighbors
        } else {
            self.neighbor_list(self.exit_id(self.seq[p - 1]))
        };
        // New move from `a` to an exit q: q closes a reversed run on either side of p.
        for &q in a_list {
            let q = q as usize;
            if dist(a, self.point(q)) >= base - MIN_GAIN_MM {
                break;
            }
            if !self.is_exit(q) {
                continue;
            }
            let m = self.pos[q / 2];
            let range = if m >= p {
                Some((p, m))
            } else if m + 2 <= p {
                Some((m + 1, p - 1))
            } else {
                None
            };
            if let Some((i, j)) = range {
                let delta = self.two_opt_delta(i, j);
                if delta < -MIN_GAIN_MM {
                    return Some((i, j, delta));
                }
            }
        }
        // New move from the entry `b` to another entry q.
        let e_b = self.entry_id(self.seq[p]);
        for &q in self.neighbor_list(e_b) {
            let q = q as usize;
            if dist(b, self.point(q)) >= base - MIN_GAIN_MM {
                break;
            }
            if self.is_exit(q) {
                continue;
            }
            let m = self.pos[q / 2];
            let (i, j) = if m > p { (p, m - 1) } else { (m, p - 1) };
            if j < n {
                let delta = self.two_opt_delta(i, j);
                if delta < -MIN_GAIN_MM {
                    return Some((i, j, delta));
                }
            }
        }
        None
    }

    /// Travel change of inserting the run with entry `u` and exit `v` between positions
    /// p-1 and p, forward and reversed.
    fn insertion_costs(&self, p: usize, u: [f64; 2], v: [f64; 2]) -> (f64, f64) {
        let x = self.a(p);
        if p < self.n() {
            let y = self.b(p);
            let xy = dist(x, y);
            (dist(x, u) + dist(v, y) - xy, dist(x, v) + dist(u, y) - xy)
        } else {
            (dist(x, u), dist(x, v))
        }
    }

    /// Looks for an improving Or-opt move of positions s..=t; returns the target position
    /// (in current numbering), whether the run is reversed, and the change of travel.
    fn or_opt(&self, s: usize, t: usize) -> Option<(usize, bool, f64)> {
        let n = self.n();
        let (u_id, v_id) = (self.entry_id(self.seq[s]), self.exit_id(self.seq[t]));
        let (u, v) = (self.point(u_id), self.point(v_id));
        let mut removal_gain = dist(self.a(s), u);
        if t + 1 < n {
            let next = self.b(t + 1);
            removal_gain += dist(v, next) - dist(self.a(s), next);
        }
        if removal_gain <= MIN_GAIN_MM {
            return None;
        }
        let neighbor_targets = self
            .neighbor_list(u_id)
            .iter()
            .chain(self.neighbor_list(v_id))
            .map(|&q| {
                let q = q as usize;
                let m = self.pos[q / 2];
                if self.is_exit(q) {
                    m + 1
                } else {
                    m
                }
            });
        let mut best: Option<(usize, bool, f64)> = None;
        for p in [0, n].into_iter().chain(neighbor_targets) {
            if (s..=t + 1).contains(&p) {
                continue;
            }
            let (fwd, bwd) = self.insertion_costs(p, u, v);
            let (reversed, added) = if bwd < fwd { (true, bwd) } else { (false, fwd) };
            let delta = added - removal_gain;
            if delta < -MIN_GAIN_MM && best.is_none_or(|b| delta < b.2) {
                best = Some((p, reversed, delta));
            }
        }
        best
    }

    /// Moves positions s..=t to between p-1 and p (current numbering), maybe reversed.
    fn apply_or_opt(&mut self, s: usize, t: usize, p: usize, reversed: bool, delta: f64) {
        let mut run: Vec<usize> = self.seq.drain(s..=t).collect();
        if reversed {
            run.reverse();
            for &c in &run {
                self.rev[c] = !self.rev[c];
            }
        }
        let len = run.len();
        let at = if p < s { p } else { p - len };
        self.seq.splice(at..at, run);
        let (lo, hi) = (s.min(at), (t + 1).max(at + len));
        for q in lo..hi.min(self.n()) {
            self.pos[self.seq[q]] = q;
        }
        self.cost += delta;
    }

    /// Curves next to positions `p`: the one before and the one at it.
    fn push_around(&self, queue: &mut WorkQueue, p: usize) {
        if p > 0 && p - 1 < self.n() {
            queue.push(self.seq[p - 1]);
        }
        if p < self.n() {
            queue.push(self.seq[p]);
        }
    }

    /// Tries the moves touching curve c; applies the first improving one and queues the
    /// curves whose travel moves changed. Returns whether a move was made.
    fn improve_curve(&mut self, c: usize, queue: &mut WorkQueue) -> bool {
        let n = self.n();
        let i = self.pos[c];
        for p in [i, i + 1] {
            if p >= n {
                continue;
            }
            if let Some((lo, hi, delta)) = self.two_opt_from_edge(p) {
                self.apply_two_opt(lo, hi, delta);
                self.push_around(queue, lo);
                self.push_around(queue, hi + 1);
                queue.push(self.seq[hi]);
                return true;
            }
        }
        // Runs of 1–3 curves containing c, and the whole tail after each of c's travel moves
        // (moving the tail elsewhere, e.g. reversed to the front, repairs a tour that starts
        // in the middle of a stack of lines, which short runs cannot).
        let mut runs = [(0usize, 0usize); 8];
        let mut run_count = 0;
        for len in 1..=3usize {
            for s in i.saturating_sub(len - 1)..=i {
                if s + len - 1 < n {
                    runs[run_count] = (s, s + len - 1);
                    run_count += 1;
                }
            }
        }
        for j in [i, i + 1] {
            if j >= 1 && j < n {
                runs[run_count] = (j, n - 1);
                run_count += 1;
            }
        }
        for &(s, t) in &runs[..run_count] {
            if let Some((p, reversed, delta)) = self.or_opt(s, t) {
                // Curves next to the three changed places, before the move.
                let mut touched = [usize::MAX; 8];
                touched[0] = self.seq[s];
                touched[1] = self.seq[t];
                for (k, q) in [s, t + 1, p].into_iter().enumerate() {
                    if q > 0 {
                        touched[2 + 2 * k] = self.seq[q - 1];
                    }
                    if q < n {
                        touched[3 + 2 * k] = self.seq[q];
                    }
                }
                self.apply_or_opt(s, t, p, reversed, delta);
                for c in touched.into_iter().filter(|&c| c != usize::MAX) {
                    queue.push(c);
                }
                return true;
            }
        }
        false
    }

    /// Improves until no queued curve has an improving move or the deadline passes.
    fn local_search(&mut self, queue: &mut WorkQueue, deadline: Instant) {
        let mut steps = 0u32;
        while let Some(c) = queue.pop() {
            steps = steps.wrapping_add(1);
            if steps.is_multiple_of(64) && Instant::now() >= deadline {
                while queue.pop().is_some() {}
                return;
            }
            while self.improve_curve(c, queue) {}
        }
    }

    /// Swaps two short adjacent runs at a random place (A B C D → A C B D, one of the runs
    /// sometimes reversed) and queues the curves around the changed travel moves.
    fn double_bridge(&mut self, rng: &mut SplitMix64, queue: &mut WorkQueue) {
        let n = self.n();
        let max_run = (n / 3).clamp(1, 30);
        let len_b = 1 + rng.below(max_run);
        let len_c = 1 + rng.below(max_run);
        if len_b + len_c > n {
            return;
        }
        let p1 = rng.below(n - len_b - len_c + 1);
        let p3 = p1 + len_b + len_c;
        let before = self.cost_between(p1, p3);
        self.seq[p1..p3].rotate_left(len_b);
        // Sometimes also turn one of the runs around, so kicks explore curve directions too.
        let flip = match rng.below(4) {
            0 => Some(p1..p1 + len_c),
            1 => Some(p1 + len_c..p3),
            _ => None,
        };
        if let Some(range) = flip {
            self.seq[range.clone()].reverse();
            for p in range {
                let c = self.seq[p];
                self.rev[c] = !self.rev[c];
            }
        }
        for p in p1..p3 {
            self.pos[self.seq[p]] = p;
        }
        self.cost += self.cost_between(p1, p3) - before;
        for p in [p1, p1 + len_c, p3] {
            self.push_around(queue, p);
        }
    }

    /// Travel of the moves into positions lo..=hi (those inside the range of a rotation and
    /// at its ends).
    fn cost_between(&self, lo: usize, hi: usize) -> f64 {
        (lo..=hi.min(self.n() - 1))
            .map(|p| dist(self.a(p), self.b(p)))
            .sum()
    }

    /// Goes back to a saved tour.
    fn restore(&mut self, seq: &[usize], rev: &[bool], cost: f64) {
        self.seq.copy_from_slice(seq);
        self.rev.copy_from_slice(rev);
        for (p, &c) in seq.iter().enumerate() {
            self.pos[c] = p;
        }
        self.cost = cost;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn random_segments(n: usize, seed: u64) -> Vec<[[f64; 2]; 2]> {
        let mut rng = SplitMix64(seed);
        let mut uniform = move || (rng.next() >> 11) as f64 / (1u64 << 53) as f64;
        (0..n)
            .map(|_| {
                let (x, y) = (100.0 * uniform(), 100.0 * uniform());
                let a = std::f64::consts::PI * uniform();
                let l = 1.0 + 5.0 * uniform();
                [[x, y], [x + l * a.cos(), y + l * a.sin()]]
            })
            .collect()
    }

    /// Brute force over all orders and directions of a tiny instance.
    fn optimum(endpoints: &[[[f64; 2]; 2]], start: [f64; 2]) -> f64 {
        fn go(
            endpoints: &[[[f64; 2]; 2]],
            at: [f64; 2],
            left: &mut Vec<usize>,
            so_far: f64,
            best: &mut f64,
        ) {
            if left.is_empty() {
                *best = best.min(so_far);
                return;
            }
            for k in 0..left.len() {
                let c = left.swap_remove(k);
                for side in 0..2 {
                    let d = so_far + dist(at, endpoints[c][side]);
                    if d < *best {
                        go(endpoints, endpoints[c][1 - side], left, d, best);
                    }
                }
                left.push(c);
                let last = left.len() - 1;
                left.swap(k, last);
            }
        }
        let mut best = f64::INFINITY;
        go(
            endpoints,
            start,
            &mut (0..endpoints.len()).collect(),
            0.0,
            &mut best,
        );
        best
    }

    fn is_permutation(ordering: &Ordering, n: usize) -> bool {
        let mut seen = vec![false; n];
        ordering.order.len() == n
            && ordering.reversed.len() == n
            && ordering
                .order
                .iter()
                .all(|&c| c < n && !std::mem::replace(&mut seen[c], true))
    }

    #[test]
    fn reaches_the_optimum_of_small_instances() {
        for seed in 0..20 {
            let endpoints = random_segments(7, seed);
            let start = [0.0, 0.0];
            let greedy = greedy_ordering(&endpoints, start);
            let settings = Settings {
                seed,
                ..Settings::default()
            };
            let result = improve(&endpoints, start, &greedy, &settings);
            assert!(is_permutation(&result, 7));
            let got = travel_mm(&endpoints, start, &result);
            let best = optimum(&endpoints, start);
            assert!(got <= best + 1e-6, "seed {seed}: {got} vs optimum {best}");
        }
    }

    #[test]
    fn incremental_cost_matches_the_tour_after_local_search() {
        let endpoints = random_segments(400, 3);
        let start = [50.0, -10.0];
        let greedy = greedy_ordering(&endpoints, start);
        let mut search = Search::new(&endpoints, start, &greedy, 10);
        let mut queue = WorkQueue::new(400);
        (0..400).for_each(|c| queue.push(c));
        search.local_search(&mut queue, Instant::now() + Duration::from_secs(10));
        let mut rng = SplitMix64(1);
        for _ in 0..50 {
            search.double_bridge(&mut rng, &mut queue);
            search.local_search(&mut queue, Instant::now() + Duration::from_secs(10));
        }
        let tour = Ordering {
            order: search.seq.clone(),
            reversed: search.rev.clone(),
        };
        assert!(is_permutation(&tour, 400));
        for (p, &c) in search.seq.iter().enumerate() {
            assert_eq!(search.pos[c], p);
        }
        let exact = travel_mm(&endpoints, start, &tour);
        assert!(
            (exact - search.cost).abs() < 1e-6 * exact,
            "{exact} vs {}",
            search.cost
        );
    }

    #[test]
    fn same_seed_same_result_and_never_worse_than_the_start() {
        let endpoints = random_segments(300, 11);
        let start = [0.0, 0.0];
        let greedy = greedy_ordering(&endpoints, start);
        let settings = Settings {
            time_budget: Duration::from_secs(30),
            kicks: 2000,
            seed: 5,
            ..Settings::default()
        };
        let a = improve(&endpoints, start, &greedy, &settings);
        let b = improve(&endpoints, start, &greedy, &settings);
        assert_eq!(a, b);
        let (ta, tg) = (
            travel_mm(&endpoints, start, &a),
            travel_mm(&endpoints, start, &greedy),
        );
        assert!(ta < 0.9 * tg, "2opt {ta} vs greedy {tg}");
        // Starting from an already optimized tour it must not get worse.
        let again = improve(&endpoints, start, &a, &settings);
        assert!(travel_mm(&endpoints, start, &again) <= ta + 1e-9);
    }
}
