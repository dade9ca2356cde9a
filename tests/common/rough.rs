//! Targets as users bring them, made here: a jittered grid with randomly chosen diagonals
//! (irregular triangles, slivers among them), waves and noisy heights, round holes, seeded.

use nalgebra::Vector3;
use shrink_morph::mesh::TriMesh;

/// How [`rough_disc`] shapes its surface.
pub struct RoughDisc {
    /// Disc radius (mm).
    pub radius_mm: f64,
    /// Grid cells across the diameter.
    pub cells: usize,
    /// Vertex jitter, as a fraction of the cell size (below ½ keeps the grid untangled).
    pub jitter: f64,
    /// Standard-deviation-like amplitude of the height noise (mm, uniform in ±√3·noise).
    pub noise_mm: f64,
    /// Radius of the sphere the disc is draped on (mm); infinite for a flat target.
    pub sphere_radius_mm: f64,
    /// Amplitude of waves added to the heights, `waves_mm`·sin(x / 9 mm)·cos(y / 11 mm).
    pub waves_mm: f64,
    /// Round holes: centre x, y and radius (mm).
    pub holes: Vec<[f64; 3]>,
    /// Seed of the jitter, the diagonals and the noise.
    pub seed: u64,
}

/// A small deterministic generator (xorshift64*), uniform in [0, 1).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_f491_4f6c_dd1d) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn symmetric(&mut self) -> f64 {
        2.0 * self.next() - 1.0
    }
}

/// The surface of `spec`: the grid's cells whose centres lie in the disc and outside every
/// hole, two triangles each (counter-clockwise seen from +z).
pub fn rough_disc(spec: &RoughDisc) -> TriMesh {
    let mut rng = Rng(spec.seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) | 1);
    let n = spec.cells;
    let h = 2.0 * spec.radius_mm / n as f64;
    let r = spec.radius_mm;
    let sphere = spec.sphere_radius_mm;
    let mut positions = Vec::with_capacity((n + 1) * (n + 1));
    for i in 0..=n {
        for j in 0..=n {
            let x = -r + h * (i as f64 + spec.jitter * rng.symmetric());
            let y = -r + h * (j as f64 + spec.jitter * rng.symmetric());
            let dome = if sphere.is_finite() {
                (sphere * sphere - x * x - y * y).max(0.0).sqrt() - sphere
            } else {
                0.0
            };
            let waves = spec.waves_mm * (x / 9.0).sin() * (y / 11.0).cos();
            let z = dome + waves + spec.noise_mm * 3f64.sqrt() * rng.symmetric();
            positions.push(Vector3::new(x, y, z));
        }
    }
    let id = |i: usize, j: usize| i * (n + 1) + j;
    let mut faces = Vec::new();
    for i in 0..n {
        for j in 0..n {
            let (cx, cy) = (-r + h * (i as f64 + 0.5), -r + h * (j as f64 + 0.5));
            let in_hole = spec
                .holes
                .iter()
                .any(|[hx, hy, hr]| (cx - hx).powi(2) + (cy - hy).powi(2) < hr * hr);
            let flip = rng.next() < 0.5;
            if cx * cx + cy * cy > r * r || in_hole {
                continue;
            }
            let (a, b, c, d) = (id(i, j), id(i + 1, j), id(i + 1, j + 1), id(i, j + 1));
            if flip {
                faces.extend([[a, b, d], [b, c, d]]);
            } else {
                faces.extend([[a, b, c], [a, c, d]]);
            }
        }
    }
    TriMesh::without_unreferenced(positions, faces).0
}

/// A rough, scan-like surface: a 100 mm disc of 60 × 60 jittered cells on a sphere of radius
/// 120 mm, with ±3.5 mm of height noise folding many triangles over their neighbours.
pub fn scan_like_cap(seed: u64, holes: Vec<[f64; 3]>) -> TriMesh {
    rough_disc(&RoughDisc {
        radius_mm: 50.0,
        cells: 60,
        jitter: 0.49,
        noise_mm: 2.0,
        sphere_radius_mm: 120.0,
        waves_mm: 0.0,
        holes,
        seed,
    })
}
