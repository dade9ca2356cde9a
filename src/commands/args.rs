//! Command-line arguments of every subcommand (CONTRACT.md "Commands"), shared by the
//! binary's parser and the command implementations.

use clap::{Args, Parser, Subcommand};
use shrink_morph::design::{ConfigError, DesignConfig, Layers, PathConfig};
use shrink_morph::{Error, Result};
use std::path::PathBuf;

/// Turns a freeform shell (triangle mesh) into G-code for a flat PLA plate that morphs into
/// it when dipped in hot water.
#[derive(Debug, Parser)]
#[command(
    name = "shrink-morph",
    version,
    about,
    long_about = None,
    after_help = "Every failure is also appended to a log: $SHRINK_MORPH_LOG if set (empty: none), \
                  else $XDG_STATE_HOME/shrink-morph/failures.log or \
                  ~/.local/state/shrink-morph/failures.log (macOS: \
                  ~/Library/Logs/shrink-morph/failures.log; Windows: \
                  %LOCALAPPDATA%\\shrink-morph\\failures.log)."
)]
pub struct Cli {
    /// Number of worker threads (default: all cores).
    #[arg(long, global = true, value_name = "N")]
    pub threads: Option<usize>,
    /// No progress bars or summaries on stderr (errors are still printed).
    #[arg(long, global = true)]
    pub quiet: bool,
    /// The command to run.
    #[command(subcommand)]
    pub command: Command,
}

/// Subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Run the whole pipeline: flatten, simulate, optimize θ2, toolpaths, G-code.
    Design(DesignArgs),
    /// Predict the 3D shape a printed plate takes once activated.
    Simulate(SimulateArgs),
    /// Run only the trajectory, ordering and G-code stages on a plate.
    Toolpaths(ToolpathsArgs),
    /// Slicer post-processing script: replace a sliced flat plate's toolpaths by a morphing plate.
    PostProcess(PostProcessArgs),
    /// Print test bars and fit a material profile from measurements.
    #[command(subcommand)]
    Calibrate(CalibrateCommand),
    /// List every trajectory and ordering plugin found, built in or on disk.
    Plugins(PluginsArgs),
    /// Rebuild report.html of a design directory from its files, without recomputing.
    Report(ReportArgs),
}

/// Printer and material selection.
#[derive(Debug, Clone, Args)]
pub struct ProfileArgs {
    /// Printer profile: a shipped name (cr10s-pro, prusa-mk3s, prusa-mk4, prusa-mk4s,
    /// prusa-core-one, bambu-x1c, bambu-p1s, bambu-a1, voron-2.4, ender3, generic-klipper,
    /// generic-rrf) or a path to a TOML file.
    #[arg(long, value_name = "NAME|FILE", default_value = shrink_morph::profiles::DEFAULT_PRINTER)]
    pub printer: String,
    /// Material profile: a shipped name (polymax-pla-grey, generic-pla) or a path to a TOML file.
    #[arg(long, value_name = "NAME|FILE", default_value = shrink_morph::profiles::DEFAULT_MATERIAL)]
    pub material: String,
}

/// `--gcode-format`: the file format of the G-code written.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum GcodeFormatArg {
    /// Plain text G-code.
    Text,
    /// Prusa binary G-code (.bgcode; Prusa MK4, MK3.9, XL, Core One).
    Binary,
}

impl From<GcodeFormatArg> for shrink_morph::profiles::GcodeFormat {
    fn from(f: GcodeFormatArg) -> Self {
        match f {
            GcodeFormatArg::Text => shrink_morph::profiles::GcodeFormat::Text,
            GcodeFormatArg::Binary => shrink_morph::profiles::GcodeFormat::Binary,
        }
    }
}

/// Trajectory, ordering and plugin search options.
#[derive(Debug, Clone, Args)]
pub struct PathArgs {
    /// Trajectory plugin that turns each layer's direction field into curves.
    #[arg(long, value_name = "PLUGIN", default_value = "stripes")]
    pub trajectory: String,
    /// Ordering plugin that chooses the order and direction of the curves.
    #[arg(long, value_name = "PLUGIN", default_value = "2opt")]
    pub ordering: String,
    /// Extra directory to search for plugin libraries (repeatable; searched first).
    #[arg(long = "plugin-dir", value_name = "DIR")]
    pub plugin_dirs: Vec<PathBuf>,
    /// Number of plates laid out on the bed in a grid and printed together.
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    pub copies: u32,
}

/// `--layers`: a layer count, or `auto`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LayerCount {
    /// This many layers.
    Fixed(u32),
    /// `design` picks the count (see [`DesignOptions::layers`]).
    Auto,
}

/// A `--layers` value that is neither a count nor `auto`.
#[derive(Debug, thiserror::Error)]
#[error("expected a number of layers or 'auto', got '{0}'")]
pub struct LayerCountError(String);

impl std::str::FromStr for LayerCount {
    type Err = LayerCountError;
    fn from_str(s: &str) -> Result<Self, LayerCountError> {
        if s.eq_ignore_ascii_case("auto") {
            return Ok(LayerCount::Auto);
        }
        s.parse()
            .map(LayerCount::Fixed)
            .map_err(|_| LayerCountError(s.to_string()))
    }
}

impl std::fmt::Display for LayerCount {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            LayerCount::Fixed(n) => write!(f, "{n}"),
            LayerCount::Auto => f.write_str("auto"),
        }
    }
}

/// Options of the design pipeline (shared by `design` and `post-process`).
#[derive(Debug, Clone, Args)]
pub struct DesignOptions {
    #[command(flatten)]
    /// Printer and material.
    pub profiles: ProfileArgs,
    /// Plate width: the largest extent of the flat plate (mm).
    #[arg(long, value_name = "MM", default_value_t = 100.0)]
    pub width: f64,
    /// Smoothing weight wD of the path directions (paper eq. 12, in the paper's units: against
    /// the distortion weighed by ½·face area in mm²; 0.1 for hemisphere, face, hat).
    #[arg(long, value_name = "WD", default_value_t = 0.0)]
    pub smoothing: f64,
    /// Weight W of the θ2 regularization: wM = W, and wL = W too unless `--theta2-smoothness`
    /// is given (METHOD.md §4 uses 0.01). Without it wM = 0.00001 and wL = 0.001;
    /// `--theta2-limit` bounds θ2. Smaller follows the target more closely, larger gives a
    /// smaller, smoother θ2.
    #[arg(long = "theta2-regularization", value_name = "W")]
    pub theta2_regularization: Option<f64>,
    /// Weight wL of θ2's gradient alone (the Laplacian term of the regularization; default
    /// 0.001, or W when `--theta2-regularization W` is given): larger keeps θ2 smooth at the
    /// scale of the mesh, which the printed curves can follow, without shrinking it.
    #[arg(long = "theta2-smoothness", value_name = "W")]
    pub theta2_smoothness: Option<f64>,
    /// Largest |θ2| (radians) the optimization may use: the layers' directions then span
    /// θ1 ± θ2/2. Beyond about 1 rad the rest curvature, linear in θ2, overstates the twist
    /// of a real print.
    #[arg(long = "theta2-limit", value_name = "RAD", default_value_t = shrink_morph::inverse::DEFAULT_THETA2_LIMIT)]
    pub theta2_limit: f64,
    /// Accuracy goal (average distance to the target, % of its bounding-box diagonal): while
    /// the simulated plate is farther, the θ2 optimization keeps going until progress nearly
    /// stops (0.1 % over 5 steps instead of 1 %). 0: always go on that long.
    #[arg(long = "accuracy-goal", value_name = "PCT", default_value_t = shrink_morph::inverse::DEFAULT_ACCURACY_GOAL_PCT)]
    pub accuracy_goal: f64,
    /// Goal for the farthest vertex (distance to the target, % of its bounding-box
    /// diagonal): when the optimized plate ends farther at some vertex (a rim that rolls),
    /// up to 3 more passes weigh the far vertices more, trading a little average distance
    /// for a smaller maximum.
    #[arg(long = "max-distance-goal", value_name = "PCT", default_value_t = shrink_morph::inverse::worst::DEFAULT_MAX_DISTANCE_GOAL_PCT)]
    pub max_distance_goal: f64,
    /// Loop-subdivide the target until it has at least this many faces.
    #[arg(long = "min-faces", value_name = "N", default_value_t = 1000)]
    pub min_faces: usize,
    /// Remesh a target with more faces than this to about this many before the design
    /// (default 10000, or --min-faces when larger); badly shaped triangles are remeshed at
    /// the target's own size. At least --min-faces.
    #[arg(long = "max-faces", value_name = "N")]
    pub max_faces: Option<usize>,
    /// Number of printed layers (default: the material's), or `auto` (design only): of the
    /// material's count ×1, ×1.5, ×2 and ×3, the two whose plates with θ2 = 0 land closest to
    /// the target are optimized and the better one is kept. Thicker plates curl less, which
    /// shallow targets need.
    #[arg(long, value_name = "N|auto")]
    pub layers: Option<LayerCount>,
    /// Skip the robustness draws of the as-printed plate (5 seeded solves under 2° of
    /// direction noise per face and layer and ±3 % scatter of λ1 and λ2).
    #[arg(long = "no-robustness")]
    pub no_robustness: bool,
    /// Traces after the first that turn each layer's field against how far its printed
    /// curves turned from the design, keeping the paths whose printed plate lands closest
    /// (0: trace the designed field once).
    #[arg(long = "path-corrections", value_name = "N", default_value_t = shrink_morph::as_printed::FollowOptions::default().max_corrections)]
    pub path_corrections: usize,
    #[command(flatten)]
    /// Toolpath strategies.
    pub paths: PathArgs,
}

impl DesignOptions {
    /// The layer count `--layers` fixes, if it fixes one (`None` for the material's or auto).
    pub fn fixed_layers(&self) -> Option<u32> {
        match self.layers {
            Some(LayerCount::Fixed(n)) => Some(n),
            _ => None,
        }
    }
}

impl DesignOptions {
    /// The library's settings for these flags.
    pub fn config(&self) -> DesignConfig {
        DesignConfig {
            width_mm: self.width,
            smoothing: self.smoothing,
            theta2_regularization: self.theta2_regularization,
            theta2_smoothness: self.theta2_smoothness,
            theta2_limit_rad: self.theta2_limit,
            accuracy_goal_pct: self.accuracy_goal,
            max_distance_goal_pct: self.max_distance_goal,
            min_faces: self.min_faces,
            max_faces: self.max_faces,
            layers: match self.layers {
                None => Layers::FromMaterial,
                Some(LayerCount::Fixed(n)) => Layers::Fixed(n),
                Some(LayerCount::Auto) => Layers::Auto,
            },
            robustness: !self.no_robustness,
            path_corrections: self.path_corrections,
            paths: PathConfig {
                trajectory: self.paths.trajectory.clone(),
                ordering: self.paths.ordering.clone(),
                plugin_dirs: self.paths.plugin_dirs.clone(),
                plugin_search_path: plugin_search_path(),
                copies: self.paths.copies,
            },
        }
    }

    /// The checked settings of these flags; an error names the flag.
    pub fn checked_config(&self) -> Result<DesignConfig> {
        let config = self.config();
        config.validate().map_err(flag_error)?;
        Ok(config)
    }
}

/// A settings error in the words of the command line: the flag, not the field.
fn flag_error(e: ConfigError) -> Error {
    let flag = match e.setting {
        "width_mm" => "--width",
        "smoothing" => "--smoothing",
        "theta2_regularization" => "--theta2-regularization",
        "theta2_smoothness" => "--theta2-smoothness",
        "theta2_limit_rad" => "--theta2-limit",
        "accuracy_goal_pct" => "--accuracy-goal",
        "max_distance_goal_pct" => "--max-distance-goal",
        "min_faces" => "--min-faces",
        "max_faces" => "--max-faces",
        "layers" => "--layers",
        other => other,
    };
    Error::usage(format!("{flag} {}", e.problem))
}

/// Environment variable holding extra plugin directories, separated like `PATH`.
pub const PLUGIN_PATH_VAR: &str = "SHRINK_MORPH_PLUGIN_PATH";

/// The plugin directories searched after `--plugin-dir`: those of [`PLUGIN_PATH_VAR`], then
/// `plugins/` beside the executable (the library skips those that do not exist).
pub fn plugin_search_path() -> Vec<PathBuf> {
    let mut dirs: Vec<PathBuf> = std::env::var_os(PLUGIN_PATH_VAR)
        .map(|value| std::env::split_paths(&value).collect())
        .unwrap_or_default();
    if let Some(dir) = std::env::current_exe()
        .ok()
        .and_then(|exe| exe.parent().map(|p| p.join("plugins")))
    {
        dirs.push(dir);
    }
    dirs
}

/// `shrink-morph design`.
#[derive(Debug, Clone, Args)]
pub struct DesignArgs {
    /// Target shell: a triangle mesh (OBJ, STL, PLY, OFF or 3MF, told by its content),
    /// topologically a disc (holes allowed).
    #[arg(value_name = "TARGET")]
    pub target: PathBuf,
    /// Output directory (default: `<stem>.morph/` next to the target).
    #[arg(long = "out-dir", value_name = "DIR")]
    pub out_dir: Option<PathBuf>,
    /// G-code file format (default: the printer profile's): binary also writes the program
    /// as plate.bgcode beside plate.gcode.
    #[arg(long = "gcode-format", value_name = "FORMAT")]
    pub gcode_format: Option<GcodeFormatArg>,
    #[command(flatten)]
    /// Pipeline options.
    pub options: DesignOptions,
}

/// `shrink-morph simulate`.
#[derive(Debug, Clone, Args)]
pub struct SimulateArgs {
    /// The plate (plate.json).
    #[arg(value_name = "PLATE.json")]
    pub plate: PathBuf,
    /// Material profile (default: the plate's own material, else polymax-pla-grey).
    #[arg(long, value_name = "NAME|FILE")]
    pub material: Option<String>,
    /// Starting 3D positions (same vertex order as the plate); default: the flat plate with a
    /// small out-of-plane perturbation.
    #[arg(long, value_name = "SHAPE.obj")]
    pub init: Option<PathBuf>,
    /// Print paths (paths.json, one layer per layer of the material): simulate the plate as
    /// printed, each face's layers along the printed curves, instead of the designed field.
    #[arg(long, value_name = "PATHS.json")]
    pub paths: Option<PathBuf>,
    /// With --paths: the target (target.obj of the design). The solve starts from it, and the
    /// distance to it and the robustness draws are printed.
    #[arg(
        long,
        value_name = "TARGET.obj",
        requires = "paths",
        conflicts_with = "init"
    )]
    pub target: Option<PathBuf>,
    /// With --paths and --target: skip the robustness draws.
    #[arg(long = "no-robustness", requires = "target")]
    pub no_robustness: bool,
    /// Where to write the equilibrium shape.
    #[arg(short = 'o', long = "output", value_name = "SHAPE.obj")]
    pub output: PathBuf,
}

/// `shrink-morph toolpaths`.
#[derive(Debug, Clone, Args)]
pub struct ToolpathsArgs {
    /// The plate (plate.json).
    #[arg(value_name = "PLATE.json")]
    pub plate: PathBuf,
    #[command(flatten)]
    /// Printer and material.
    pub profiles: ProfileArgs,
    #[command(flatten)]
    /// Toolpath strategies.
    pub paths: PathArgs,
    /// Where to write the G-code.
    #[arg(short = 'o', long = "output", value_name = "OUT.gcode")]
    pub output: PathBuf,
    /// G-code file format (default: the printer profile's).
    #[arg(long = "gcode-format", value_name = "FORMAT")]
    pub gcode_format: Option<GcodeFormatArg>,
    /// Also write the ordered paths (paths.json).
    #[arg(long = "paths", value_name = "PATHS.json")]
    pub paths_out: Option<PathBuf>,
}

/// `shrink-morph post-process`.
#[derive(Debug, Clone, Args)]
pub struct PostProcessArgs {
    /// Target shell, in any format `design` reads (default: from a `; shrink-morph target = …`
    /// line in the start G-code).
    #[arg(long, value_name = "TARGET")]
    pub target: Option<PathBuf>,
    /// Also write the design's files (plate.json, report.json, simulated.obj, …) here.
    #[arg(long = "out-dir", value_name = "DIR")]
    pub out_dir: Option<PathBuf>,
    /// Design again even when the cache has this design (`$SHRINK_MORPH_CACHE_DIR`, else
    /// `$XDG_CACHE_HOME/shrink-morph` or `~/.cache/shrink-morph`).
    #[arg(long = "no-cache")]
    pub no_cache: bool,
    #[command(flatten)]
    /// Pipeline options.
    pub options: DesignOptions,
    /// The slicer's G-code file, text or binary (PrusaSlicer 2.7+ `.bgcode`), rewritten in
    /// place in the same form (always the last argument).
    #[arg(value_name = "GCODE_FILE")]
    pub gcode: PathBuf,
}

/// `shrink-morph calibrate`.
#[derive(Debug, Subcommand)]
pub enum CalibrateCommand {
    /// Write G-code for test bars with parallel paths, one set of settings per bar.
    Print(CalibratePrintArgs),
    /// Fit a material profile from measured bars.
    Fit(CalibrateFitArgs),
}

/// `shrink-morph calibrate print`.
#[derive(Debug, Clone, Args)]
pub struct CalibratePrintArgs {
    #[command(flatten)]
    /// Printer and material.
    pub profiles: ProfileArgs,
    /// Number of bars.
    #[arg(long, value_name = "N", default_value_t = 3)]
    pub bars: u32,
    /// Layer heights to test, one per bar (mm, comma-separated; one value: all bars;
    /// default: the material's).
    #[arg(long = "layer-heights", value_name = "MM,...", value_delimiter = ',')]
    pub layer_heights: Vec<f64>,
    /// Nozzle temperatures to test, one per bar (°C, comma-separated; one value: all bars;
    /// default: the material's). The first layer keeps the material's first-layer offset.
    #[arg(long, value_name = "C,...", value_delimiter = ',')]
    pub temperatures: Vec<f64>,
    /// Bar length along the paths (mm).
    #[arg(long, value_name = "MM", default_value_t = 80.0)]
    pub length: f64,
    /// Bar width across the paths (mm).
    #[arg(long, value_name = "MM", default_value_t = 20.0)]
    pub width: f64,
    /// Bar thickness (mm; default: the material's layers × layer height, 0.8 mm for the
    /// shipped materials); each bar prints round(thickness / layer height) layers.
    #[arg(long, value_name = "MM")]
    pub thickness: Option<f64>,
    /// Gap between neighbouring bars on the bed (mm).
    #[arg(long, value_name = "MM", default_value_t = 10.0)]
    pub gap: f64,
    /// Do not cut the notches that number the bars (bar N: N notches at its +X end).
    #[arg(long = "no-notches")]
    pub no_notches: bool,
    /// Where to write the measurement sheet (default: next to the G-code, `<stem>.sheet.toml`).
    #[arg(long, value_name = "SHEET.toml")]
    pub sheet: Option<PathBuf>,
    /// Where to write the G-code.
    #[arg(short = 'o', long = "output", value_name = "calib.gcode")]
    pub output: PathBuf,
}

/// `shrink-morph calibrate fit`.
#[derive(Debug, Clone, Args)]
pub struct CalibrateFitArgs {
    /// Measurements (TOML).
    #[arg(value_name = "MEASUREMENTS.toml")]
    pub measurements: PathBuf,
    /// Where to write the fitted material profile.
    #[arg(short = 'o', long = "output", value_name = "MATERIAL.toml")]
    pub output: PathBuf,
}

/// `shrink-morph plugins`.
#[derive(Debug, Clone, Args)]
pub struct PluginsArgs {
    /// Extra directory to search for plugin libraries (repeatable; searched first).
    #[arg(long = "plugin-dir", value_name = "DIR")]
    pub plugin_dirs: Vec<PathBuf>,
}

/// `shrink-morph report`.
#[derive(Debug, Clone, Args)]
pub struct ReportArgs {
    /// A design's output directory (plate.json, paths.json, report.json, target.obj,
    /// simulated*.obj); report.html is written into it.
    #[arg(value_name = "DIR")]
    pub dir: PathBuf,
}
