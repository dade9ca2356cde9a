//! Helpers shared by the unit tests of the mesh module: a deterministic random number
//! generator (the crate has no `rand` dependency) and small hand-built meshes.

use nalgebra::Vector3;

use super::TriMesh;

/// SplitMix64: tiny, deterministic, good enough for random test data.
pub struct TestRng(u64);

impl TestRng {
    /// A generator with the given seed.
    pub fn new(seed: u64) -> Self {
        TestRng(seed)
    }

    /// Next raw 64-bit value.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        let unit = (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64;
        lo + (hi - lo) * unit
    }
}

/// An `n × n`-cell grid over [0, 1]², two counter-clockwise triangles per cell, with the
/// interior vertices moved randomly by up to `jitter` cell sizes (so cotangent weights are
/// not all equal) and height `z(x, y)`.
pub fn jittered_grid(n: usize, jitter: f64, seed: u64, z: impl Fn(f64, f64) -> f64) -> TriMesh {
    let mut rng = TestRng::new(seed);
    let h = 1.0 / n as f64;
    let mut positions = Vec::with_capacity((n + 1) * (n + 1));
    for j in 0..=n {
        for i in 0..=n {
            let mut x = i as f64 * h;
            let mut y = j as f64 * h;
            if i > 0 && i < n && j > 0 && j < n {
                x += rng.uniform(-jitter, jitter) * h;
                y += rng.uniform(-jitter, jitter) * h;
            }
            positions.push(Vector3::new(x, y, z(x, y)));
        }
    }
    let index = |i: usize, j: usize| j * (n + 1) + i;
    let mut faces = Vec::with_capacity(2 * n * n);
    for j in 0..n {
        for i in 0..n {
            faces.push([index(i, j), index(i + 1, j), index(i + 1, j + 1)]);
            faces.push([index(i, j), index(i + 1, j + 1), index(i, j + 1)]);
        }
    }
    TriMesh::new(positions, faces)
}
