//! Benchmark of the forward simulation (issue 3, item 6): the "initial simulation" of
//! `design`, i.e. the equilibrium solve with θ2 = 0 started from the target shape, for the
//! saddle (2048 faces), beetle (2112 faces) and face (3996 faces) meshes at the paper's widths.
//!
//! Run: `cargo run --release --example bench_simulate [MESH_DIR]` (default
//! `/work/shared/meshes`). Prints iterations, time per iteration, total time and peak memory.
//!
//! STAND-INS (until the real stages are merged, see the report line "plate: stand-in"):
//! the plate is a Tutte embedding of the target (uniform weights, boundary on a circle by arc
//! length) scaled to the target's area divided by λ1·λ2, then 50 anisotropic local/global
//! (ARAP-like) steps towards singular values (1/λ1, 1/λ2), with θ1 per face the direction of the smallest eigenvector of FᵀF (F the
//! plate→target Jacobian) instead of the ARAP flattening of METHOD.md §2; the face mesh is
//! subdivided by midpoint (1→4) subdivision instead of Loop subdivision; OBJ files are read by a
//! minimal `v`/`f` reader.

use nalgebra::{Matrix3x2, Vector2, Vector3};
use shrink_morph::mesh::Topology;
use shrink_morph::profiles::{load_material, DEFAULT_MATERIAL};
use shrink_morph::simulate::{EquilibriumSolver, NewtonOptions, ShellModel};
use std::collections::HashMap;
use std::time::Instant;

/// Minimal OBJ reader: `v x y z` and `f a b c ...` (1-based, `a/b/c` tokens, polygons fanned).
fn read_obj(path: &str) -> (Vec<Vector3<f64>>, Vec<[usize; 3]>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let mut positions = Vec::new();
    let mut faces = Vec::new();
    for line in text.lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f64> = it.take(3).map(|t| t.parse().unwrap()).collect();
                positions.push(Vector3::new(c[0], c[1], c[2]));
            }
            Some("f") => {
                let idx: Vec<usize> = it
                    .map(|t| t.split('/').next().unwrap().parse::<usize>().unwrap() - 1)
                    .collect();
                for k in 1..idx.len() - 1 {
                    faces.push([idx[0], idx[k], idx[k + 1]]);
                }
            }
            _ => {}
        }
    }
    (positions, faces)
}

/// Midpoint subdivision (each triangle into four), a stand-in for Loop subdivision.
fn midpoint_subdivide(
    positions: &[Vector3<f64>],
    faces: &[[usize; 3]],
) -> (Vec<Vector3<f64>>, Vec<[usize; 3]>) {
    let mut pos = positions.to_vec();
    let mut mid: HashMap<(usize, usize), usize> = HashMap::new();
    let mut midpoint = |a: usize, b: usize, pos: &mut Vec<Vector3<f64>>| {
        *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
            pos.push(0.5 * (pos[a] + pos[b]));
            pos.len() - 1
        })
    };
    let mut out = Vec::with_capacity(faces.len() * 4);
    for &[a, b, c] in faces {
        let ab = midpoint(a, b, &mut pos);
        let bc = midpoint(b, c, &mut pos);
        let ca = midpoint(c, a, &mut pos);
        out.extend_from_slice(&[[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
    }
    (pos, out)
}

/// Plate stand-in: Tutte embedding (uniform weights, longest boundary loop on a circle by arc
/// length), scaled so that its area is the target's divided by λ1·λ2.
fn stand_in_plate(
    target: &[Vector3<f64>],
    faces: &[[usize; 3]],
    topology: &Topology,
    area_ratio: f64,
) -> Vec<Vector2<f64>> {
    let n = target.len();
    let boundary = topology
        .boundary_loops
        .iter()
        .max_by(|a, b| {
            let per = |l: &Vec<usize>| -> f64 {
                (0..l.len())
                    .map(|i| (target[l[i]] - target[l[(i + 1) % l.len()]]).norm())
                    .sum()
            };
            per(a).total_cmp(&per(b))
        })
        .expect("the mesh has a boundary");
    let perimeter: f64 = (0..boundary.len())
        .map(|i| (target[boundary[i]] - target[boundary[(i + 1) % boundary.len()]]).norm())
        .sum();
    let mut pinned = vec![None; n];
    let mut arc = 0.0;
    for i in 0..boundary.len() {
        let a = std::f64::consts::TAU * arc / perimeter;
        pinned[boundary[i]] = Some(Vector2::new(a.cos(), a.sin()));
        arc += (target[boundary[i]] - target[boundary[(i + 1) % boundary.len()]]).norm();
    }
    let mut index = vec![usize::MAX; n];
    let mut free = 0;
    for v in 0..n {
        if pinned[v].is_none() {
            index[v] = free;
            free += 1;
        }
    }
    let mut neighbours: Vec<Vec<usize>> = vec![Vec::new(); n];
    for e in &topology.edges {
        neighbours[e[0]].push(e[1]);
        neighbours[e[1]].push(e[0]);
    }
    let mut triplets = Vec::new();
    let mut rhs = faer::Mat::<f64>::zeros(free, 2);
    for v in 0..n {
        if index[v] == usize::MAX {
            continue;
        }
        triplets.push(faer::sparse::Triplet::new(
            index[v],
            index[v],
            neighbours[v].len() as f64,
        ));
        for &w in &neighbours[v] {
            match pinned[w] {
                Some(p) => {
                    rhs[(index[v], 0)] += p.x;
                    rhs[(index[v], 1)] += p.y;
                }
                None => triplets.push(faer::sparse::Triplet::new(index[v], index[w], -1.0)),
            }
        }
    }
    let lap =
        faer::sparse::SparseColMat::<usize, f64>::try_new_from_triplets(free, free, &triplets)
            .expect("Laplacian");
    let lu = lap.sp_lu().expect("Tutte system");
    use faer::linalg::solvers::Solve;
    lu.solve_in_place(&mut rhs);
    let mut plate: Vec<Vector2<f64>> = (0..n)
        .map(|v| pinned[v].unwrap_or_else(|| Vector2::new(rhs[(index[v], 0)], rhs[(index[v], 1)])))
        .collect();
    let area = |p: &[Vector2<f64>]| -> f64 {
        faces
            .iter()
            .map(|f| 0.5 * (p[f[1]] - p[f[0]]).perp(&(p[f[2]] - p[f[0]])))
            .sum()
    };
    let target_area: f64 = faces
        .iter()
        .map(|f| {
            0.5 * (target[f[1]] - target[f[0]])
                .cross(&(target[f[2]] - target[f[0]]))
                .norm()
        })
        .sum();
    let plate_area = area(&plate);
    let s = (target_area / area_ratio / plate_area.abs()).sqrt();
    for p in &mut plate {
        *p *= s;
        if plate_area < 0.0 {
            p.y = -p.y;
        }
    }
    plate
}

/// Anisotropic local/global flattening (a short stand-in for METHOD.md §2): starting from
/// `plate`, alternate per-face SVD projections of the target→plate Jacobian onto singular
/// values (1/λ1, 1/λ2) with a cotangent-Laplacian global solve (one vertex pinned).
fn anisotropic_arap(
    target: &[Vector3<f64>],
    faces: &[[usize; 3]],
    plate: &mut [Vector2<f64>],
    lambda: (f64, f64),
    iterations: usize,
) {
    use faer::linalg::solvers::Solve;
    let n = target.len();
    // Per face: isometric 2D coordinates of the target triangle and cotangent weights.
    let local: Vec<[Vector2<f64>; 3]> = faces
        .iter()
        .map(|f| {
            let (a, b, c) = (target[f[0]], target[f[1]], target[f[2]]);
            let e1 = b - a;
            let e2 = c - a;
            let l1 = e1.norm();
            [
                Vector2::zeros(),
                Vector2::new(l1, 0.0),
                Vector2::new(e2.dot(&e1) / l1, e1.cross(&e2).norm() / l1),
            ]
        })
        .collect();
    let cot = |q: &[Vector2<f64>; 3], k: usize| {
        let (u, v) = (q[(k + 1) % 3] - q[k], q[(k + 2) % 3] - q[k]);
        u.dot(&v) / u.perp(&v).abs()
    };
    let pinned = 0usize;
    let idx = |v: usize| if v < pinned { v } else { v - 1 };
    let mut triplets = Vec::new();
    for (f, face) in faces.iter().enumerate() {
        for k in 0..3 {
            let w = 0.5 * cot(&local[f], k);
            let (i, j) = (face[(k + 1) % 3], face[(k + 2) % 3]);
            for (a, b, val) in [(i, i, w), (j, j, w), (i, j, -w), (j, i, -w)] {
                if a != pinned && b != pinned {
                    triplets.push(faer::sparse::Triplet::new(idx(a), idx(b), val));
                }
            }
        }
    }
    let lap =
        faer::sparse::SparseColMat::<usize, f64>::try_new_from_triplets(n - 1, n - 1, &triplets)
            .expect("Laplacian");
    let llt = lap
        .sp_cholesky(faer::Side::Lower)
        .expect("cotangent Laplacian is SPD");
    let big = 1.0 / lambda.0.min(lambda.1);
    let small = 1.0 / lambda.0.max(lambda.1);
    for _ in 0..iterations {
        // Local step: closest map with the target singular values.
        let rotations: Vec<nalgebra::Matrix2<f64>> = faces
            .iter()
            .zip(&local)
            .map(|(f, q)| {
                let p = nalgebra::Matrix2::from_columns(&[
                    plate[f[1]] - plate[f[0]],
                    plate[f[2]] - plate[f[0]],
                ]);
                let qm = nalgebra::Matrix2::from_columns(&[q[1] - q[0], q[2] - q[0]]);
                let j = p * qm.try_inverse().expect("target face is not degenerate");
                let svd = j.svd(true, true);
                let (mut u, vt) = (svd.u.unwrap(), svd.v_t.unwrap());
                let order = if svd.singular_values[0] >= svd.singular_values[1] {
                    [big, small]
                } else {
                    [small, big]
                };
                if (u * vt).determinant() < 0.0 {
                    let c = u.column(1).into_owned();
                    u.set_column(1, &(-c));
                }
                u * nalgebra::Matrix2::new(order[0], 0.0, 0.0, order[1]) * vt
            })
            .collect();
        // Global step.
        let mut rhs = faer::Mat::<f64>::zeros(n - 1, 2);
        for (f, face) in faces.iter().enumerate() {
            for k in 0..3 {
                let w = 0.5 * cot(&local[f], k);
                let (a, b) = ((k + 1) % 3, (k + 2) % 3);
                let (i, j) = (face[a], face[b]);
                let d = rotations[f] * (local[f][a] - local[f][b]);
                for (v, other, sign) in [(i, j, 1.0), (j, i, -1.0)] {
                    if v == pinned {
                        continue;
                    }
                    rhs[(idx(v), 0)] += sign * w * d.x;
                    rhs[(idx(v), 1)] += sign * w * d.y;
                    if other == pinned {
                        rhs[(idx(v), 0)] += w * plate[pinned].x;
                        rhs[(idx(v), 1)] += w * plate[pinned].y;
                    }
                }
            }
        }
        llt.solve_in_place(&mut rhs);
        for v in 0..n {
            if v != pinned {
                plate[v] = Vector2::new(rhs[(idx(v), 0)], rhs[(idx(v), 1)]);
            }
        }
    }
}

/// θ1 per face: smallest eigenvector of FᵀF, F the plate→target Jacobian.
fn metric_theta1(
    plate: &[Vector2<f64>],
    target: &[Vector3<f64>],
    faces: &[[usize; 3]],
) -> Vec<f64> {
    faces
        .iter()
        .map(|&[a, b, c]| {
            let rest = nalgebra::Matrix2::from_columns(&[plate[b] - plate[a], plate[c] - plate[a]]);
            let def = Matrix3x2::from_columns(&[target[b] - target[a], target[c] - target[a]]);
            let f = def
                * rest
                    .try_inverse()
                    .unwrap_or_else(nalgebra::Matrix2::identity);
            let eig = nalgebra::SymmetricEigen::new(f.transpose() * f);
            let k = if eig.eigenvalues[0] <= eig.eigenvalues[1] {
                0
            } else {
                1
            };
            let dir = eig.eigenvectors.column(k);
            dir[1].atan2(dir[0])
        })
        .collect()
}

/// CPU time (user + system, all threads) of this process so far (s), from /proc/self/stat.
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // Fields after the command name (which is in parentheses): utime is the 12th, stime 13th.
    let rest = stat.rsplit(')').next().unwrap_or("");
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields.get(11).and_then(|v| v.parse().ok()).unwrap_or(0.0)
        + fields.get(12).and_then(|v| v.parse().ok()).unwrap_or(0.0);
    ticks / 100.0
}

fn peak_memory_kib() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

fn main() {
    let dir = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "/work/shared/meshes".to_string());
    let material = load_material(DEFAULT_MATERIAL).expect("shipped material");
    let (l1, l2) = (material.shrinkage.lambda1, material.shrinkage.lambda2);
    let cases = [
        ("saddle", 100.0, false, 2.5),
        ("beetle", 200.0, false, 4.8),
        ("face", 200.0, true, 17.4),
    ];
    println!("plate: stand-in (Tutte + 50 anisotropic local/global steps, θ1 from FᵀF), not the real flattening");
    println!(
        "{:<8} {:>6} {:>6} {:>6} {:>5} {:>10} {:>9} {:>10} {:>10} {:>8}",
        "mesh",
        "faces",
        "verts",
        "iters",
        "proj",
        "ms/iter",
        "total s",
        "decrement",
        "ref. C++ s",
        "speed-up"
    );
    for (name, width, subdivide, reference_s) in cases {
        let (mut target, mut faces) = read_obj(&format!("{dir}/{name}.obj"));
        if subdivide {
            // Stand-in for Loop subdivision (midpoint, 1→4).
            (target, faces) = midpoint_subdivide(&target, &faces);
        }
        let lo = target
            .iter()
            .fold(Vector3::repeat(f64::INFINITY), |m, p| m.inf(p));
        let hi = target
            .iter()
            .fold(Vector3::repeat(f64::NEG_INFINITY), |m, p| m.sup(p));
        let s = width / (hi - lo).max();
        for p in &mut target {
            *p = (*p - lo) * s;
        }
        let topology = Topology::build(target.len(), &faces).expect("manifold mesh");
        let mut plate = stand_in_plate(&target, &faces, &topology, l1 * l2);
        let arap_iters = std::env::var("BENCH_ARAP")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(50);
        anisotropic_arap(&target, &faces, &mut plate, (l1, l2), arap_iters);
        {
            let m = ShellModel::new(
                &plate,
                &faces,
                &topology,
                &metric_theta1(&plate, &target, &faces),
                &material,
            )
            .unwrap();
            println!(
                "  start energy {:.4}",
                m.energy(&target, &vec![0.0; plate.len()]).unwrap()
            );
        }
        let theta1 = metric_theta1(&plate, &target, &faces);
        let cpu_start = cpu_seconds();
        let setup = Instant::now();
        let model =
            ShellModel::new(&plate, &faces, &topology, &theta1, &material).expect("valid plate");
        let mut solver = EquilibriumSolver::new(&model).expect("solver");
        let setup_s = setup.elapsed().as_secs_f64();
        let theta2 = vec![0.0; plate.len()];
        let options = NewtonOptions {
            parallel_factorization: std::env::var_os("BENCH_PARALLEL_FACTORIZATION").is_some(),
            ..NewtonOptions::default()
        };
        let eq = solver
            .solve(&model, &theta2, &target, &options)
            .expect("solve");
        println!("  final energy {:.4}", eq.energy);
        let flipped = faces
            .iter()
            .filter(|f| (plate[f[1]] - plate[f[0]]).perp(&(plate[f[2]] - plate[f[0]])) <= 0.0)
            .count();
        if flipped > 0 {
            println!("  note: {flipped} stand-in plate faces are flipped");
        }
        let total = setup_s + eq.seconds;
        let cpu = cpu_seconds() - cpu_start;
        println!(
            "{:<8} {:>6} {:>6} {:>6} {:>5} {:>10.1} {:>9.3} {:>10.2e} {:>10.1} {:>7.1}x",
            name,
            faces.len(),
            plate.len(),
            eq.iterations,
            eq.projected_iterations,
            1e3 * eq.seconds / eq.iterations.max(1) as f64,
            total,
            eq.decrement,
            reference_s,
            reference_s / total
        );
        if std::env::var_os("BENCH_TRACE").is_some() {
            for (i, (dec, t, exact)) in eq.history.iter().enumerate() {
                println!(
                    "    {i:3} decrement {dec:10.3e} step {t:8.2e} {}",
                    if *exact { "exact" } else { "projected" }
                );
            }
        }
        if !eq.converged {
            println!("  WARNING: {name} did not converge");
        }
        println!(
            "  factor nonzeros {}; setup {:.3} s (model, pattern, symbolic factorization); derivatives {:.3} s, factorization {:.3} s, line search {:.3} s; CPU time {:.2} s (all threads)",
            solver.factor_nonzeros(), setup_s, eq.seconds_derivatives, eq.seconds_factorization, eq.seconds_line_search, cpu
        );
    }
    match peak_memory_kib() {
        Some(kib) => println!("peak memory (VmHWM): {:.1} MiB", kib as f64 / 1024.0),
        None => println!("peak memory: /proc/self/status unavailable"),
    }
}
