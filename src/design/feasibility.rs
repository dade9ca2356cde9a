//! What limits a design's accuracy, in the user's terms, measured on the target and its
//! plate: lengths that shrinking by λ1 along the paths and λ2 across cannot make, and
//! curvature far from the plate's own curl along its paths (Δλ/(λ1·h), METHOD.md §3), in
//! either direction: much tighter, or nearly flat (a plate that curls by itself cannot stay
//! flat). Each region is weighed by the share of the far vertices it holds, so a finding
//! is reported where the plate actually ends far.

use crate::formats::report::{Distance, Feasibility, FeasibilityLimit};
use crate::mesh::TriMesh;
use crate::simulate::ShellModel;
use nalgebra::{Matrix2, Vector3};

/// A face's length error (largest relative deviation of its path-frame stretches from λ1,
/// λ2, or of their angle from square) beyond which its lengths count as out of reach.
const IN_PLANE_ERROR: f64 = 0.02;
/// Curvature beyond this multiple of the natural curl counts as far tighter.
const TIGHT_FACTOR: f64 = 3.0;
/// Curvature below this fraction of the natural curl counts as nearly flat (symmetric to
/// [`TIGHT_FACTOR`]: a 100 × 10 mm cap, radius 130 mm against 31 mm, is one; it lands
/// closer on a thicker plate, docs/design.md).
const FLAT_FACTOR: f64 = 1.0 / 3.0;
/// A region is reported when it holds at least this share of the far vertices.
const REPORTED_FAR_SHARE: f64 = 0.2;

/// What [`assess`] measures.
pub struct FeasibilityInputs<'a> {
    /// The target at the plate's scale.
    pub target: &'a TriMesh,
    /// The plate's shell model (its θ1 and laminate).
    pub model: &'a ShellModel,
    /// Per-vertex distance of the plate's shape to the target (mm).
    pub distances_mm: &'a [f64],
    /// Their summary (% of the bounding-box diagonal).
    pub distance: &'a Distance,
    /// Accuracy goal (average, %): vertices farther than it count as far.
    pub accuracy_goal_pct: f64,
    /// Farthest-vertex goal (%).
    pub max_distance_goal_pct: f64,
    /// Whether `--layers auto` already chose the layer count (its advice is then left out).
    pub layers_chosen: bool,
}

/// Per-face kind of region, by the thresholds above.
#[derive(Clone, Copy, PartialEq)]
enum Region {
    InPlane,
    Tight,
    Flat,
}

const REGIONS: [(Region, &str); 3] = [
    (Region::InPlane, "in_plane"),
    (Region::Tight, "tighter_than_curl"),
    (Region::Flat, "flatter_than_curl"),
];

/// One face's measures.
struct FaceMeasure {
    area: f64,
    length_error: f64,
    /// Largest principal curvature magnitude (mm⁻¹).
    curvature: f64,
}

/// Measures what limits the plate of `inputs`; `target.positions` and the model's faces
/// must match (the design's target at the plate's scale).
pub fn assess(inputs: &FeasibilityInputs<'_>) -> Feasibility {
    let FeasibilityInputs {
        target, distance, ..
    } = inputs;
    let natural = natural_curl(inputs.model);
    let faces = face_measures(target, inputs.model);
    let diagonal = target.bounding_box_diagonal();
    let far_mm = inputs.accuracy_goal_pct / 100.0 * diagonal;
    let far: Vec<bool> = inputs.distances_mm.iter().map(|&d| d > far_mm).collect();
    let far_count = far.iter().filter(|&&f| f).count();
    let meets_goals = distance.avg_pct <= inputs.accuracy_goal_pct
        && distance.max_pct <= inputs.max_distance_goal_pct;
    let mut limits = Vec::new();
    for (region, kind) in REGIONS {
        let in_region: Vec<bool> = faces
            .iter()
            .map(|m| classify(m, natural) == Some(region))
            .collect();
        let Some(limit) = region_limit(RegionInputs {
            region,
            target,
            faces: &faces,
            in_region: &in_region,
            far: &far,
            far_count,
        }) else {
            continue;
        };
        limits.push(FeasibilityLimit {
            kind: kind.to_string(),
            explanation: explain(region, &limit, natural),
            ..limit
        });
    }
    let advice = if meets_goals {
        Vec::new()
    } else {
        advise(&limits, inputs.layers_chosen)
    };
    Feasibility {
        meets_goals,
        natural_curl_radius_mm: 1.0 / natural,
        far_vertices_pct: 100.0 * far_count as f64 / far.len().max(1) as f64,
        limits,
        advice,
    }
}

/// Curvature (mm⁻¹) the plate takes along its paths by itself: B̄'s path component with
/// θ2 = 0, over the path stretch λ1².
fn natural_curl(model: &ShellModel) -> f64 {
    let (lambda1, _) = model.lambdas();
    model.rest_second_form(0.0)[(0, 0)].abs() / (lambda1 * lambda1)
}

fn face_measures(target: &TriMesh, model: &ShellModel) -> Vec<FaceMeasure> {
    let (lambda1, lambda2) = model.lambdas();
    (0..target.face_count())
        .map(|f| {
            let fg = model.deformation_gradient(f, &target.positions);
            let (along, across): (Vector3<f64>, Vector3<f64>) =
                (fg.column(0).into(), fg.column(1).into());
            let shear = along.dot(&across) / (along.norm() * across.norm()).max(f64::MIN_POSITIVE);
            let length_error = (along.norm() / lambda1 - 1.0)
                .abs()
                .max((across.norm() / lambda2 - 1.0).abs())
                .max(shear.abs());
            FaceMeasure {
                area: target.face_area(f),
                length_error,
                curvature: largest_principal(model.path_frame_curvature(f, &target.positions)),
            }
        })
        .collect()
}

/// Largest |eigenvalue| of a symmetric 2×2 curvature.
fn largest_principal(k: Matrix2<f64>) -> f64 {
    let mean = 0.5 * (k[(0, 0)] + k[(1, 1)]);
    let half_gap = (0.25 * (k[(0, 0)] - k[(1, 1)]).powi(2) + k[(0, 1)] * k[(1, 0)])
        .max(0.0)
        .sqrt();
    mean.abs() + half_gap
}

/// The region a face belongs to (in-plane first: lengths decide the shape before bending).
fn classify(m: &FaceMeasure, natural: f64) -> Option<Region> {
    if m.length_error > IN_PLANE_ERROR {
        Some(Region::InPlane)
    } else if m.curvature > TIGHT_FACTOR * natural {
        Some(Region::Tight)
    } else if m.curvature < FLAT_FACTOR * natural {
        Some(Region::Flat)
    } else {
        None
    }
}

struct RegionInputs<'a> {
    region: Region,
    target: &'a TriMesh,
    faces: &'a [FaceMeasure],
    in_region: &'a [bool],
    far: &'a [bool],
    far_count: usize,
}

/// The region's figures (kind and explanation left empty), when it holds enough of the far
/// vertices; a vertex lies in the region when one of its faces does.
fn region_limit(r: RegionInputs<'_>) -> Option<FeasibilityLimit> {
    let total_area: f64 = r.faces.iter().map(|m| m.area).sum();
    let region: Vec<&FaceMeasure> = r
        .faces
        .iter()
        .zip(r.in_region)
        .filter(|(_, &i)| i)
        .map(|(m, _)| m)
        .collect();
    if region.is_empty() || r.far_count == 0 {
        return None;
    }
    let mut vertex_in = vec![false; r.far.len()];
    for (face, _) in r.target.faces.iter().zip(r.in_region).filter(|(_, &i)| i) {
        for &v in face {
            vertex_in[v] = true;
        }
    }
    let far_in = vertex_in
        .iter()
        .zip(r.far)
        .filter(|(&i, &f)| i && f)
        .count();
    let far_share = far_in as f64 / r.far_count as f64;
    if far_share < REPORTED_FAR_SHARE {
        return None;
    }
    let area: f64 = region.iter().map(|m| m.area).sum();
    Some(FeasibilityLimit {
        area_pct: 100.0 * area / total_area,
        far_vertices_pct: 100.0 * far_share,
        measure: weighted_median(&region, r.region == Region::InPlane),
        ..FeasibilityLimit::default()
    })
}

/// Area-weighted median of the region's length error (%) when `in_plane`, else of its
/// curvature radius (mm).
fn weighted_median(region: &[&FaceMeasure], in_plane: bool) -> f64 {
    let mut values: Vec<(f64, f64)> = region
        .iter()
        .map(|m| {
            let value = if in_plane {
                100.0 * m.length_error
            } else {
                1.0 / m.curvature.max(f64::MIN_POSITIVE)
            };
            (value, m.area)
        })
        .collect();
    values.sort_by(|a, b| a.0.total_cmp(&b.0));
    let half = 0.5 * values.iter().map(|v| v.1).sum::<f64>();
    let mut acc = 0.0;
    for (value, area) in &values {
        acc += area;
        if acc >= half {
            return *value;
        }
    }
    values.last().map_or(0.0, |v| v.0)
}

/// A curvature radius (mm) from which a region is called flat in words.
const FLAT_RADIUS_MM: f64 = 10_000.0;

fn explain(region: Region, limit: &FeasibilityLimit, natural: f64) -> String {
    let share = format!(
        "{:.0} % of the far vertices lie where",
        limit.far_vertices_pct
    );
    let radius = 1.0 / natural;
    match region {
        Region::InPlane => format!(
            "{share} the target's lengths cannot be made by shrinking along and across the paths ({:.0} % of its area, lengths off by {:.1} %)",
            limit.area_pct, limit.measure
        ),
        Region::Tight => format!(
            "{share} the target curves far tighter than the plate's own curl ({:.0} % of its area, radius {:.0} mm against {radius:.0} mm)",
            limit.area_pct, limit.measure
        ),
        Region::Flat => {
            let how = if limit.measure >= FLAT_RADIUS_MM {
                "flat".to_string()
            } else {
                format!("radius {:.0} mm", limit.measure)
            };
            format!(
                "{share} the target is nearly flat ({:.0} % of its area, {how}): the plate curls by itself to a radius of about {radius:.0} mm and cannot stay flat",
                limit.area_pct
            )
        }
    }
}

fn advise(limits: &[FeasibilityLimit], layers_chosen: bool) -> Vec<String> {
    let mut sorted: Vec<&FeasibilityLimit> = limits.iter().collect();
    sorted.sort_by(|a, b| b.far_vertices_pct.total_cmp(&a.far_vertices_pct));
    let mut advice: Vec<&str> = Vec::new();
    for limit in sorted {
        let tips: &[&str] = match limit.kind.as_str() {
            "flatter_than_curl" => &[
                "--layers auto: a thicker plate curls less",
                "a smaller --width: the shape's curvature grows toward the plate's curl",
            ],
            // No layer count: `--layers auto` only tries thicker plates, and a thinner one
            // lands farther as printed (docs/method.md, "No thinner plate for tight curves").
            "tighter_than_curl" => {
                &["a larger --width: the shape's curvature shrinks toward the plate's curl"]
            }
            _ => &["another material (calibrate one): no setting changes how much a plate shrinks along and across its paths"],
        };
        advice.extend(tips);
    }
    advice.push("--layers auto");
    advice.push("--smoothing 0.1: smoother paths, which the printed curves follow more closely");
    let mut kept: Vec<String> = Vec::new();
    for tip in advice {
        let layers_tip = tip.starts_with("--layers auto");
        let repeated = kept
            .iter()
            .any(|k| k == tip || (layers_tip && k.starts_with("--layers auto")));
        let unwanted = layers_tip && layers_chosen;
        if !(repeated || unwanted) {
            kept.push(tip.to_string());
        }
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{shapes, Topology};
    use crate::profiles::load_material;
    use nalgebra::Vector2;

    /// The model of a plate that shrinks exactly onto `target`'s xy projection: paths along
    /// x (θ1 = 0), the plate stretched by 1/λ1, 1/λ2 (`exact`), or the projection itself.
    fn model_of(target: &TriMesh, exact: bool) -> ShellModel {
        let material = load_material("polymax-pla-grey").unwrap();
        let (l1, l2) = (material.shrinkage.lambda1, material.shrinkage.lambda2);
        let (sx, sy) = if exact {
            (1.0 / l1, 1.0 / l2)
        } else {
            (1.0, 1.0)
        };
        let plate: Vec<Vector2<f64>> = target
            .positions
            .iter()
            .map(|p| Vector2::new(sx * p.x, sy * p.y))
            .collect();
        let topology = Topology::build(target.vertex_count(), &target.faces).unwrap();
        let theta1 = vec![0.0; target.face_count()];
        ShellModel::new(&plate, &target.faces, &topology, &theta1, &material).unwrap()
    }

    fn assess_with(target: &TriMesh, model: &ShellModel, avg_pct: f64) -> Feasibility {
        let diagonal = target.bounding_box_diagonal();
        let distances = vec![avg_pct / 100.0 * diagonal; target.vertex_count()];
        assess(&FeasibilityInputs {
            target,
            model,
            distances_mm: &distances,
            distance: &Distance {
                avg_pct,
                max_pct: avg_pct,
            },
            accuracy_goal_pct: 0.3,
            max_distance_goal_pct: 3.0,
            layers_chosen: false,
        })
    }

    #[test]
    fn natural_curl_is_delta_lambda_over_lambda1_h() {
        // METHOD.md §3: |κ| = Δλ/(λ1·h) ≈ 0.0321 mm⁻¹ for the default material.
        let disc = shapes::disc(20.0, 6).unwrap();
        let f = assess_with(&disc, &model_of(&disc, true), 0.1);
        let material = load_material("polymax-pla-grey").unwrap();
        let expected = material.shrinkage.lambda1 * material.simulation_thickness_mm()
            / material.shrinkage.delta_lambda;
        assert!(
            (f.natural_curl_radius_mm - expected).abs() < 1e-9 * expected,
            "{f:?}"
        );
        assert!((f.natural_curl_radius_mm - 31.1).abs() < 0.2, "{f:?}");
        // Within the goals: the findings stay, nothing to try.
        assert!(f.meets_goals && f.advice.is_empty(), "{f:?}");
    }

    #[test]
    fn a_flat_target_is_flatter_than_the_plate_curls() {
        let disc = shapes::disc(20.0, 6).unwrap();
        let f = assess_with(&disc, &model_of(&disc, true), 0.9);
        assert!(!f.meets_goals);
        assert_eq!(f.limits.len(), 1, "{f:?}");
        let flat = &f.limits[0];
        assert_eq!(flat.kind, "flatter_than_curl");
        assert!(
            (flat.area_pct - 100.0).abs() < 1e-9 && (flat.far_vertices_pct - 100.0).abs() < 1e-9
        );
        assert!(
            flat.explanation.contains("cannot stay flat"),
            "{}",
            flat.explanation
        );
        assert!(f.advice[0].starts_with("--layers auto"), "{:?}", f.advice);
    }

    #[test]
    fn tight_curvature_and_wrong_lengths_are_named() {
        // A 5 mm radius cylinder: six times the plate's own curl.
        let tube = shapes::cylinder_patch(5.0, 2.0, 20.0, 8).unwrap();
        let f = assess_with(&tube, &model_of(&tube, true), 0.9);
        let kinds: Vec<&str> = f.limits.iter().map(|l| l.kind.as_str()).collect();
        assert!(
            kinds.contains(&"tighter_than_curl") || kinds.contains(&"in_plane"),
            "{f:?}"
        );
        // A plate that does not shrink by λ1, λ2 onto the target: its lengths are off.
        let disc = shapes::disc(20.0, 6).unwrap();
        let f = assess_with(&disc, &model_of(&disc, false), 0.9);
        let in_plane = f.limits.iter().find(|l| l.kind == "in_plane").unwrap();
        // Along x the target is 1/λ1 = 1.72 times what the plate shrinks to: 72 % off.
        assert!((in_plane.measure - 72.4).abs() < 0.5, "{in_plane:?}");
        assert!(
            f.advice[0].starts_with("another material"),
            "{:?}",
            f.advice
        );
    }

    #[test]
    fn tight_curvature_is_advised_a_larger_width_not_a_layer_count() {
        let tight = FeasibilityLimit {
            kind: "tighter_than_curl".into(),
            area_pct: 30.0,
            far_vertices_pct: 60.0,
            measure: 8.0,
            explanation: String::new(),
        };
        let advice = advise(&[tight], false);
        assert!(advice[0].starts_with("a larger --width"), "{advice:?}");
        // `--layers auto` stays among the general tips, but nothing promises a thinner plate.
        assert!(!advice.iter().any(|a| a.contains("thinner")), "{advice:?}");
    }
}
