//! Why the stripe solver or the quality measures refuse their input or fail. Vertex and face
//! numbers in the messages (and in the variants) are 1-based, as OBJ files number them.

use shrink_morph_geometry::TopologyError;
use shrink_morph_plugin_api::PluginError;

/// Every way [`crate::StripeSolver`], [`crate::stripe_curves`] and [`crate::layer_quality`]
/// can fail.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum StripeError {
    /// The plate has no vertices or no faces.
    #[error("the plate has no vertices or no faces")]
    EmptyPlate,
    /// Plate vertex `.0` (1-based) has a non-finite coordinate.
    #[error("plate vertex {0} is not finite")]
    VertexNotFinite(usize),
    /// Plate face `face` (1-based) refers to a vertex past the `vertex_count` given.
    #[error("plate face {face} refers to a vertex beyond the {vertex_count} given")]
    VertexOutOfRange { face: usize, vertex_count: usize },
    /// Plate face `.0` (1-based) names one vertex twice.
    #[error("plate face {0} repeats a vertex")]
    RepeatedVertex(usize),
    /// Plate face `.0` (1-based) has zero (or negative, or NaN) area.
    #[error("plate face {0} has zero area")]
    ZeroArea(usize),
    /// More than two faces share the plate edge between vertices `a` and `b` (1-based).
    #[error("plate edge between vertices {a} and {b} is shared by more than two faces")]
    NonManifoldEdge { a: usize, b: usize },
    /// The plate's faces are no manifold in another way than [`StripeError::NonManifoldEdge`].
    #[error("{0}")]
    Topology(TopologyError),
    /// Refinement of the plate kept marking edges (a guard against a pathological loop).
    #[error("plate refinement did not terminate")]
    RefinementDidNotTerminate,
    /// A field has `given` values, but the plate has `expected` of what they belong to
    /// (`what` in the plural is "face angles", "vertex angles", …; `per` "faces" or
    /// "vertices").
    #[error("{given} {what} given for {expected} {per}")]
    WrongCount {
        given: usize,
        what: String,
        expected: usize,
        per: &'static str,
    },
    /// A field value (`what`: "face angle", "vertex angle", …) is NaN or infinite.
    #[error("a {0} is not finite")]
    NotFinite(String),
    /// A warm start of `given` values for a refined plate that needs `needed` finite ones.
    #[error("warm start has {given} values, the refined plate needs {needed} finite ones")]
    WarmStartMismatch { given: usize, needed: usize },
    /// The stripe spacing given to the solver (mm) is not a positive number.
    #[error("stripe spacing must be positive, got {0} mm")]
    SolverSpacing(f64),
    /// The spacing given to [`crate::layer_quality`] is not a positive number.
    #[error("spacing must be positive, got {0}")]
    QualitySpacing(f64),
    /// Stripe option `name` must be positive and finite.
    #[error("stripe option {name} must be positive, got {value}")]
    OptionNotPositive { name: &'static str, value: f64 },
    /// `min_edge_spacings` is larger than `max_edge_spacings`.
    #[error("stripe option min_edge_spacings exceeds max_edge_spacings")]
    EdgeSpacingsCrossed,
    /// A tolerance option is negative or NaN.
    #[error("stripe tolerances must be non-negative")]
    NegativeTolerance,
    /// The symbolic Cholesky factorization of the system's pattern failed (faer's report).
    #[error("symbolic Cholesky of the stripe system failed: {0}")]
    SymbolicFactorization(String),
    /// The numeric Cholesky factorization of the shifted energy failed (faer's report).
    #[error("Cholesky of the stripe energy failed: {0}")]
    Factorization(String),
    /// The starting vector of inverse iteration has zero or non-finite mass norm.
    #[error("the initial stripe solution is zero or not finite")]
    ZeroInitialSolution,
    /// An inverse iteration step produced a zero or non-finite vector.
    #[error("inverse iteration of the stripe energy broke down")]
    IterationBrokeDown,
}

impl From<StripeError> for PluginError {
    /// Numerical failures are the plugin's; everything else is the request's fault.
    fn from(e: StripeError) -> Self {
        match e {
            StripeError::RefinementDidNotTerminate
            | StripeError::SymbolicFactorization(_)
            | StripeError::Factorization(_)
            | StripeError::ZeroInitialSolution
            | StripeError::IterationBrokeDown => PluginError::Failed(e.to_string()),
            _ => PluginError::InvalidRequest(e.to_string()),
        }
    }
}
