//! The settings of a design run, with their defaults and their checks.

use std::path::PathBuf;

/// Faces above which a target is remeshed when [`DesignConfig::max_faces`] is not set: finer
/// targets land no closer as printed and take about twice as long to design per 50 % more
/// faces; coarser ones land less predictably (measured in the commit that set it).
pub const DEFAULT_MAX_FACES: usize = 10_000;

/// How many layers the plate has.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Layers {
    /// The material profile's layer count.
    #[default]
    FromMaterial,
    /// This many layers (at least 2).
    Fixed(u32),
    /// Tries the material's ×1, ×1.5, ×2 and ×3 ([`super::layer_candidates`]) and keeps the
    /// one that lands closest.
    Auto,
}

impl Layers {
    /// The fixed count, if one was asked for.
    pub fn fixed(self) -> Option<u32> {
        match self {
            Layers::Fixed(n) => Some(n),
            _ => None,
        }
    }
}

/// Which plugins make the paths, and how many copies of the plate the G-code prints.
#[derive(Debug, Clone, PartialEq)]
pub struct PathConfig {
    /// Trajectory plugin name.
    pub trajectory: String,
    /// Ordering plugin name.
    pub ordering: String,
    /// Directories searched for plugins after the built-in ones; each must exist.
    pub plugin_dirs: Vec<PathBuf>,
    /// Directories searched after [`Self::plugin_dirs`], each skipped when missing (the
    /// command line puts `SHRINK_MORPH_PLUGIN_PATH` and `plugins/` beside the executable here).
    pub plugin_search_path: Vec<PathBuf>,
    /// Copies of the plate on the bed (at least 1).
    pub copies: u32,
}

impl Default for PathConfig {
    fn default() -> Self {
        PathConfig {
            trajectory: "stripes".into(),
            ordering: "2opt".into(),
            plugin_dirs: Vec::new(),
            plugin_search_path: Vec::new(),
            copies: 1,
        }
    }
}

/// Everything a design depends on besides the target and the profiles.
#[derive(Debug, Clone, PartialEq)]
pub struct DesignConfig {
    /// Width of the plate's bounding box (mm, > 0): the target is scaled to it.
    pub width_mm: f64,
    /// Flattening's θ1 smoothness weight wD (≥ 0; METHOD.md §2).
    pub smoothing: f64,
    /// θ2's mass regularization wM (> 0); `None` is [`crate::inverse::DEFAULT_REGULARIZATION`].
    /// It also sets the smoothness wL when [`Self::theta2_smoothness`] is `None`.
    pub theta2_regularization: Option<f64>,
    /// θ2's smoothness regularization wL (> 0); `None` is the regularization's value, or
    /// [`crate::inverse::DEFAULT_SMOOTHNESS`].
    pub theta2_smoothness: Option<f64>,
    /// Bound on |θ2| (radians, > 0; infinite for none).
    pub theta2_limit_rad: f64,
    /// Average distance (% of the bounding-box diagonal, ≥ 0) beyond which vertices count as
    /// far in the optimization.
    pub accuracy_goal_pct: f64,
    /// Distance at the farthest vertex (% of the diagonal, > 0) the worst-vertex passes aim for.
    pub max_distance_goal_pct: f64,
    /// The target is subdivided until it has at least this many faces (≥ 1).
    pub min_faces: usize,
    /// A target with more faces is remeshed to about this many before the design (≥
    /// [`Self::min_faces`]); `None` is [`DEFAULT_MAX_FACES`], or `min_faces` when larger.
    pub max_faces: Option<usize>,
    /// Layer count.
    pub layers: Layers,
    /// Whether the as-printed plate gets its robustness draws.
    pub robustness: bool,
    /// Most corrections of each layer's field toward its printed curves.
    pub path_corrections: usize,
    /// Plugins and copies.
    pub paths: PathConfig,
}

impl Default for DesignConfig {
    fn default() -> Self {
        DesignConfig {
            width_mm: 100.0,
            smoothing: 0.0,
            theta2_regularization: None,
            theta2_smoothness: None,
            theta2_limit_rad: crate::inverse::DEFAULT_THETA2_LIMIT,
            accuracy_goal_pct: crate::inverse::DEFAULT_ACCURACY_GOAL_PCT,
            max_distance_goal_pct: crate::inverse::worst::DEFAULT_MAX_DISTANCE_GOAL_PCT,
            min_faces: 1000,
            max_faces: None,
            layers: Layers::FromMaterial,
            robustness: true,
            path_corrections: crate::as_printed::FollowOptions::default().max_corrections,
            paths: PathConfig::default(),
        }
    }
}

/// A setting of [`DesignConfig`] out of its range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{setting} {problem}")]
pub struct ConfigError {
    /// The field of [`DesignConfig`] at fault (`width_mm`, `theta2_limit_rad`, …).
    pub setting: &'static str,
    /// What is wrong, with the value given ("must be a positive number of mm, got -1").
    pub problem: String,
}

impl ConfigError {
    fn new(setting: &'static str, problem: String) -> Self {
        ConfigError { setting, problem }
    }
}

impl DesignConfig {
    /// Checks every setting's range; the first one out of range is the error.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let positive = |x: f64| x.is_finite() && x > 0.0;
        let non_negative = |x: f64| x.is_finite() && x >= 0.0;
        if !positive(self.width_mm) {
            let problem = format!("must be a positive number of mm, got {}", self.width_mm);
            return Err(ConfigError::new("width_mm", problem));
        }
        if !non_negative(self.smoothing) {
            let problem = format!("must be zero or positive, got {}", self.smoothing);
            return Err(ConfigError::new("smoothing", problem));
        }
        for (setting, weight) in [
            ("theta2_regularization", self.theta2_regularization),
            ("theta2_smoothness", self.theta2_smoothness),
        ] {
            if let Some(w) = weight.filter(|&w| !positive(w)) {
                let problem = format!("must be a positive number, got {w}");
                return Err(ConfigError::new(setting, problem));
            }
        }
        if self.theta2_limit_rad.is_nan() || self.theta2_limit_rad <= 0.0 {
            let problem = format!(
                "must be a positive number of radians, got {}",
                self.theta2_limit_rad
            );
            return Err(ConfigError::new("theta2_limit_rad", problem));
        }
        if !non_negative(self.accuracy_goal_pct) {
            let problem = format!(
                "must be zero or a positive percentage, got {}",
                self.accuracy_goal_pct
            );
            return Err(ConfigError::new("accuracy_goal_pct", problem));
        }
        if !positive(self.max_distance_goal_pct) {
            let problem = format!(
                "must be a positive percentage, got {}",
                self.max_distance_goal_pct
            );
            return Err(ConfigError::new("max_distance_goal_pct", problem));
        }
        if self.min_faces == 0 {
            return Err(ConfigError::new("min_faces", "must be at least 1".into()));
        }
        if let Some(max) = self.max_faces.filter(|&max| max < self.min_faces) {
            let problem = format!(
                "must be at least the minimum face count ({}), got {max}",
                self.min_faces
            );
            return Err(ConfigError::new("max_faces", problem));
        }
        match self.layers {
            Layers::Fixed(layers) if layers < 2 => Err(ConfigError::new(
                "layers",
                format!("must be at least 2, got {layers}"),
            )),
            _ => Ok(()),
        }
    }

    /// The face count above which the target is remeshed, after defaults.
    pub fn max_faces(&self) -> usize {
        self.max_faces
            .unwrap_or(DEFAULT_MAX_FACES.max(self.min_faces))
    }

    /// The θ2 regularization weights (wM, wL) after defaults.
    pub fn theta2_weights(&self) -> (f64, f64) {
        let mass = self
            .theta2_regularization
            .unwrap_or(crate::inverse::DEFAULT_REGULARIZATION);
        let smooth = self.theta2_smoothness.unwrap_or(
            self.theta2_regularization
                .unwrap_or(crate::inverse::DEFAULT_SMOOTHNESS),
        );
        (mass, smooth)
    }
}

impl From<ConfigError> for crate::Error {
    fn from(e: ConfigError) -> Self {
        crate::Error::usage(e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_defaults_are_valid_and_each_range_is_checked_by_name() {
        assert_eq!(DesignConfig::default().validate(), Ok(()));
        type Break = fn(&mut DesignConfig);
        let cases: [(&str, Break); 9] = [
            ("width_mm", |c| c.width_mm = 0.0),
            ("smoothing", |c| c.smoothing = -1.0),
            ("theta2_regularization", |c| {
                c.theta2_regularization = Some(0.0)
            }),
            ("theta2_smoothness", |c| {
                c.theta2_smoothness = Some(f64::NAN)
            }),
            ("theta2_limit_rad", |c| c.theta2_limit_rad = -0.5),
            ("accuracy_goal_pct", |c| c.accuracy_goal_pct = f64::INFINITY),
            ("max_distance_goal_pct", |c| c.max_distance_goal_pct = 0.0),
            ("min_faces", |c| c.min_faces = 0),
            ("layers", |c| c.layers = Layers::Fixed(1)),
        ];
        for (setting, break_it) in cases {
            let mut config = DesignConfig::default();
            break_it(&mut config);
            let err = config.validate().unwrap_err();
            assert_eq!(err.setting, setting, "{err}");
            assert!(err.to_string().starts_with(setting), "{err}");
        }
    }

    #[test]
    fn max_faces_defaults_above_min_faces_and_may_not_be_below_it() {
        let mut c = DesignConfig::default();
        assert_eq!(c.max_faces(), DEFAULT_MAX_FACES);
        c.min_faces = 17_152;
        assert_eq!(c.max_faces(), 17_152);
        assert_eq!(c.validate(), Ok(()));
        c.max_faces = Some(17_151);
        assert_eq!(c.validate().unwrap_err().setting, "max_faces");
        c.max_faces = Some(17_152);
        assert_eq!(c.validate(), Ok(()));
    }

    #[test]
    fn the_smoothness_follows_the_regularization_unless_set() {
        let mut c = DesignConfig::default();
        assert_eq!(
            c.theta2_weights(),
            (
                crate::inverse::DEFAULT_REGULARIZATION,
                crate::inverse::DEFAULT_SMOOTHNESS
            )
        );
        c.theta2_regularization = Some(0.5);
        assert_eq!(c.theta2_weights(), (0.5, 0.5));
        c.theta2_smoothness = Some(0.25);
        assert_eq!(c.theta2_weights(), (0.5, 0.25));
        // An infinite limit means none.
        c.theta2_limit_rad = f64::INFINITY;
        assert_eq!(c.validate(), Ok(()));
    }
}
