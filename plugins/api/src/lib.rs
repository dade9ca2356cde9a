//! C ABI shared by the shrink-morph host and its trajectory and ordering plugins
//! (METHOD.md §6 "Toolpaths" and §7 "Ordering").
//!
//! A plugin is a shared library exporting one `extern "C"` function, [`ENTRY_SYMBOL`], that
//! returns a pointer to a static [`PluginDescriptor`]: ABI version (always the first field, so
//! a host can refuse a foreign layout before reading anything else), kind, name, plugin
//! version and function pointers. Everything crossing the boundary is `#[repr(C)]`; the same
//! ABI is documented for C/C++ authors in `shrink_morph_plugin.h` next to this crate.
//!
//! Memory ownership: inputs belong to the host and are only valid during the call; outputs
//! and error messages are allocated by the plugin and handed back to the plugin's own free
//! functions (named in its descriptor), so host and plugin never mix allocators.
//!
//! For Rust plugins, [`trajectory_plugin!`] / [`ordering_plugin!`] turn a safe function into
//! a descriptor (catching panics and turning them and [`PluginError`]s into error messages), and
//! [`export_plugin!`] exports it under [`ENTRY_SYMBOL`] from a `cdylib`.

mod error;
pub mod glue;
pub mod options;

use std::ffi::c_char;

pub use error::PluginError;
pub use options::{OptionError, Options};

/// Version of this ABI, written by the macros of this crate. Version 2 added
/// [`PluginDescriptor::generate_layers`] at the end of the descriptor; a host of version 2
/// still loads descriptors of version 1 ([`OLDEST_ABI_VERSION`]) and refuses any other.
pub const ABI_VERSION: u32 = 2;

/// Oldest descriptor version a host of this ABI loads: version 1, the descriptor without
/// [`PluginDescriptor::generate_layers`] (its layout is this one's without the last field).
pub const OLDEST_ABI_VERSION: u32 = 1;

/// Name of the entry symbol every plugin library exports:
/// `const PluginDescriptor *shrink_morph_plugin_descriptor(void)`.
pub const ENTRY_SYMBOL: &str = "shrink_morph_plugin_descriptor";

/// [`PluginDescriptor::kind`] of a trajectory plugin (direction field → curves).
pub const KIND_TRAJECTORY: u32 = 1;
/// [`PluginDescriptor::kind`] of an ordering plugin (curves → order and directions).
pub const KIND_ORDERING: u32 = 2;

/// Return value of a plugin call that succeeded (the output is filled).
pub const STATUS_OK: i32 = 0;
/// Return value of a plugin call that failed (the error message may be set).
pub const STATUS_ERROR: i32 = 1;

/// Input of a trajectory plugin: one layer of the flat plate and its direction field.
///
/// All pointers are owned by the host and valid only during the call.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct TrajectoryInput {
    /// Number of plate vertices.
    pub vertex_count: usize,
    /// Plate vertex positions, `2 * vertex_count` values `x0, y0, x1, y1, …` in mm.
    pub vertices_xy: *const f64,
    /// Number of triangles.
    pub face_count: usize,
    /// Triangles, `3 * face_count` 0-based vertex indices, counter-clockwise.
    pub faces: *const u32,
    /// Direction of the path at each vertex for this layer, `vertex_count` values in radians
    /// on the plate. It is a line field: θ and θ + π are the same direction.
    pub field_angle_rad: *const f64,
    /// Distance between neighbouring curves (the nozzle width), mm.
    pub spacing_mm: f64,
    /// Layer number, 1 = the bottom layer (as in `paths.json`).
    pub layer_index: u32,
    /// Number of layers of the plate.
    pub layer_count: u32,
    /// Thickness of one layer, mm.
    pub layer_height_mm: f64,
    /// Height of the top of this layer above the bed, mm.
    pub layer_z_mm: f64,
    /// Options as a NUL-terminated UTF-8 string of `key=value` items separated by commas or
    /// whitespace (see [`Options`]); never null, possibly empty.
    pub options: *const c_char,
    /// Seed for any randomness; the same input and seed must give the same output.
    pub seed: u64,
}

/// Curves returned by a trajectory plugin, freed by its `free_curves`.
///
/// Curve `i` is made of points `offsets[i] .. offsets[i + 1]`; `offsets` has `curve_count + 1`
/// entries, starting at 0 and ending at `point_count`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct CurvesOutput {
    /// Number of curves.
    pub curve_count: usize,
    /// Start of each curve in the point list, `curve_count + 1` entries.
    pub offsets: *mut usize,
    /// Total number of points.
    pub point_count: usize,
    /// Points, `2 * point_count` values `x0, y0, …` in plate coordinates (mm).
    pub points_xy: *mut f64,
}

impl CurvesOutput {
    /// An output holding nothing, what the host passes in before the call.
    pub const fn empty() -> Self {
        CurvesOutput {
            curve_count: 0,
            offsets: std::ptr::null_mut(),
            point_count: 0,
            points_xy: std::ptr::null_mut(),
        }
    }
}

/// Input of an ordering plugin: the curves of one layer and where the nozzle starts.
///
/// All pointers are owned by the host and valid only during the call.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct OrderingInput {
    /// Number of curves.
    pub curve_count: usize,
    /// Start of each curve in the point list, `curve_count + 1` entries (as in
    /// [`CurvesOutput`]); the endpoints of curve `i` are points `offsets[i]` and
    /// `offsets[i + 1] - 1`.
    pub offsets: *const usize,
    /// Total number of points.
    pub point_count: usize,
    /// Points, `2 * point_count` values, mm.
    pub points_xy: *const f64,
    /// Nozzle position before the first curve, `[x, y]` in mm.
    pub start_xy: [f64; 2],
    /// Options, as in [`TrajectoryInput::options`].
    pub options: *const c_char,
    /// Seed for any randomness.
    pub seed: u64,
}

/// Result of an ordering plugin, freed by its `free_ordering`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct OrderingOutput {
    /// Number of entries of both arrays; must equal the number of input curves.
    pub count: usize,
    /// Print order: `order[k]` is the input curve printed k-th; a permutation of `0..count`.
    pub order: *mut usize,
    /// Per input curve (indexed like the input): 1 if it is printed from its last point to
    /// its first, 0 otherwise.
    pub reversed: *mut u8,
}

impl OrderingOutput {
    /// An output holding nothing, what the host passes in before the call.
    pub const fn empty() -> Self {
        OrderingOutput {
            count: 0,
            order: std::ptr::null_mut(),
            reversed: std::ptr::null_mut(),
        }
    }
}

/// `int generate(const TrajectoryInput *, CurvesOutput *, char **error)`: fills the output
/// and returns [`STATUS_OK`], or returns [`STATUS_ERROR`] and may set `*error` to a message
/// allocated by the plugin (freed by its `free_error`).
pub type GenerateFn = unsafe extern "C" fn(
    input: *const TrajectoryInput,
    output: *mut CurvesOutput,
    error: *mut *mut c_char,
) -> i32;

/// `int generate_layers(const TrajectoryInput *inputs, size_t count, CurvesOutput *outputs,
/// char **error)` (ABI version 2): every layer of one plate in one call. `inputs[0..count]`
/// share the plate (vertices, faces), the spacing and the options, bottom layer first; on
/// [`STATUS_OK`] `outputs[i]` holds layer `inputs[i]`'s curves (each released by
/// `free_curves`), on [`STATUS_ERROR`] none is filled. A layer's curves may depend on the
/// other layers of the call (a plugin may start one layer's solve from another's), but the
/// outputs must be a deterministic function of all inputs, whatever the number of threads.
pub type GenerateLayersFn = unsafe extern "C" fn(
    inputs: *const TrajectoryInput,
    count: usize,
    outputs: *mut CurvesOutput,
    error: *mut *mut c_char,
) -> i32;

/// `void free_curves(CurvesOutput *)`: releases what `generate` put into the output.
pub type FreeCurvesFn = unsafe extern "C" fn(output: *mut CurvesOutput);

/// `int order(const OrderingInput *, OrderingOutput *, char **error)`, as [`GenerateFn`].
pub type OrderFn = unsafe extern "C" fn(
    input: *const OrderingInput,
    output: *mut OrderingOutput,
    error: *mut *mut c_char,
) -> i32;

/// `void free_ordering(OrderingOutput *)`: releases what `order` put into the output.
pub type FreeOrderingFn = unsafe extern "C" fn(output: *mut OrderingOutput);

/// `void free_error(char *)`: releases an error message set by the plugin.
pub type FreeErrorFn = unsafe extern "C" fn(message: *mut c_char);

/// What a plugin's entry symbol returns, a pointer to static data valid while the library
/// is loaded.
///
/// `abi_version` comes first and stays first in every future ABI version. A trajectory
/// plugin sets `generate` and `free_curves` (and may set `generate_layers`), an ordering
/// plugin `order` and `free_ordering`; the others are null. `free_error` is always set.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct PluginDescriptor {
    /// [`ABI_VERSION`]; a version-1 descriptor ends before `generate_layers`.
    pub abi_version: u32,
    /// [`KIND_TRAJECTORY`] or [`KIND_ORDERING`].
    pub kind: u32,
    /// Name users select the plugin by (`--trajectory NAME`), NUL-terminated: ASCII letters,
    /// digits, `-`, `_` and `.`.
    pub name: *const c_char,
    /// Version of the plugin itself, NUL-terminated (e.g. `"1.2.0"`).
    pub plugin_version: *const c_char,
    /// One line saying what the plugin does and its options, NUL-terminated; may be null.
    pub description: *const c_char,
    /// Trajectory entry point.
    pub generate: Option<GenerateFn>,
    /// Releases trajectory output.
    pub free_curves: Option<FreeCurvesFn>,
    /// Ordering entry point.
    pub order: Option<OrderFn>,
    /// Releases ordering output.
    pub free_ordering: Option<FreeOrderingFn>,
    /// Releases error messages.
    pub free_error: Option<FreeErrorFn>,
    /// Optional trajectory entry point for every layer of a plate at once (ABI version 2);
    /// the host calls `generate` layer by layer when it is null.
    pub generate_layers: Option<GenerateLayersFn>,
}

// SAFETY: a descriptor is immutable static data: pointers to static strings and to functions
// that the ABI requires to be callable from any thread.
unsafe impl Sync for PluginDescriptor {}

/// Signature of the entry symbol.
pub type EntryFn = unsafe extern "C" fn() -> *const PluginDescriptor;

/// One layer given to a trajectory plugin, as safe Rust slices.
#[derive(Debug, Clone, Copy)]
pub struct TrajectoryRequest<'a> {
    /// Plate vertex positions, mm.
    pub vertices: &'a [[f64; 2]],
    /// Triangles, 0-based, counter-clockwise.
    pub faces: &'a [[u32; 3]],
    /// Line-field angle per vertex, radians.
    pub field_angle_rad: &'a [f64],
    /// Curve spacing, mm.
    pub spacing_mm: f64,
    /// Layer number, 1 = bottom.
    pub layer_index: u32,
    /// Number of layers.
    pub layer_count: u32,
    /// Thickness of one layer, mm.
    pub layer_height_mm: f64,
    /// Height of the top of this layer, mm.
    pub layer_z_mm: f64,
    /// The `key=value` options string.
    pub options: &'a str,
    /// Seed for any randomness.
    pub seed: u64,
}

/// Curves of one layer given to an ordering plugin, as safe Rust slices.
#[derive(Debug, Clone, Copy)]
pub struct OrderingRequest<'a> {
    /// `curve_count + 1` offsets into `points`.
    pub offsets: &'a [usize],
    /// All curve points, mm.
    pub points: &'a [[f64; 2]],
    /// Nozzle position before the first curve, mm.
    pub start: [f64; 2],
    /// The `key=value` options string.
    pub options: &'a str,
    /// Seed for any randomness.
    pub seed: u64,
}

impl OrderingRequest<'_> {
    /// Number of curves.
    pub fn curve_count(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// First and last point of curve `i`.
    pub fn endpoints(&self, i: usize) -> [[f64; 2]; 2] {
        let first = self.offsets[i];
        let last = self.offsets[i + 1] - 1;
        [self.points[first], self.points[last]]
    }
}

/// Print order and directions chosen by an ordering plugin.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Ordering {
    /// `order[k]` is the input curve printed k-th.
    pub order: Vec<usize>,
    /// Per input curve: printed from its last point to its first.
    pub reversed: Vec<bool>,
}

/// Safe signature of a Rust trajectory plugin.
pub type TrajectoryFn = fn(&TrajectoryRequest<'_>) -> Result<Vec<Vec<[f64; 2]>>, PluginError>;

/// Safe signature of a Rust trajectory plugin's [`GenerateLayersFn`]: every layer of one
/// plate (same vertices, faces, spacing and options, bottom first), one list of curves per
/// layer in the same order.
pub type TrajectoryLayersFn =
    fn(&[TrajectoryRequest<'_>]) -> Result<Vec<Vec<Vec<[f64; 2]>>>, PluginError>;

/// Safe signature of a Rust ordering plugin.
pub type OrderingFn = fn(&OrderingRequest<'_>) -> Result<Ordering, PluginError>;

/// Builds a static trajectory [`PluginDescriptor`] around a safe function and defines
/// `pub fn descriptor() -> &'static PluginDescriptor` in the calling module.
///
/// ```ignore
/// shrink_morph_plugin_api::trajectory_plugin! {
///     name: "raster", version: "0.1.0", description: "parallel lines", generate: my_generate
/// }
/// ```
/// The function has the type [`TrajectoryFn`]; a panic inside it becomes an error message.
/// An optional last item `generate_layers: my_layers` (a [`TrajectoryLayersFn`]) also sets
/// [`PluginDescriptor::generate_layers`].
#[macro_export]
macro_rules! trajectory_plugin {
    (name: $name:literal, version: $version:literal, description: $description:literal,
     generate: $generate:path $(,)?) => {
        $crate::trajectory_plugin!(@descriptor $name, $version, $description, $generate, None);
    };
    (name: $name:literal, version: $version:literal, description: $description:literal,
     generate: $generate:path, generate_layers: $layers:path $(,)?) => {
        unsafe extern "C" fn __shrink_morph_generate_layers(
            inputs: *const $crate::TrajectoryInput,
            count: usize,
            outputs: *mut $crate::CurvesOutput,
            error: *mut *mut ::std::ffi::c_char,
        ) -> i32 {
            // SAFETY: the host upholds the ABI contract for the pointers.
            unsafe { $crate::glue::generate_layers_via($layers, inputs, count, outputs, error) }
        }

        $crate::trajectory_plugin!(
            @descriptor $name, $version, $description, $generate,
            Some(__shrink_morph_generate_layers)
        );
    };
    (@descriptor $name:literal, $version:literal, $description:literal, $generate:path,
     $layers:expr) => {
        unsafe extern "C" fn __shrink_morph_generate(
            input: *const $crate::TrajectoryInput,
            output: *mut $crate::CurvesOutput,
            error: *mut *mut ::std::ffi::c_char,
        ) -> i32 {
            // SAFETY: the host upholds the ABI contract for the pointers.
            unsafe { $crate::glue::generate_via($generate, input, output, error) }
        }

        static __SHRINK_MORPH_DESCRIPTOR: $crate::PluginDescriptor = $crate::PluginDescriptor {
            abi_version: $crate::ABI_VERSION,
            kind: $crate::KIND_TRAJECTORY,
            name: concat!($name, "\0").as_ptr().cast(),
            plugin_version: concat!($version, "\0").as_ptr().cast(),
            description: concat!($description, "\0").as_ptr().cast(),
            generate: Some(__shrink_morph_generate),
            free_curves: Some($crate::glue::free_curves),
            order: None,
            free_ordering: None,
            free_error: Some($crate::glue::free_error),
            generate_layers: $layers,
        };

        /// The plugin's descriptor, as exported by its shared library.
        pub fn descriptor() -> &'static $crate::PluginDescriptor {
            &__SHRINK_MORPH_DESCRIPTOR
        }
    };
}

/// Builds a static ordering [`PluginDescriptor`] around a safe function of type
/// [`OrderingFn`] and defines `pub fn descriptor()`, as [`trajectory_plugin!`] does.
#[macro_export]
macro_rules! ordering_plugin {
    (name: $name:literal, version: $version:literal, description: $description:literal,
     order: $order:path $(,)?) => {
        unsafe extern "C" fn __shrink_morph_order(
            input: *const $crate::OrderingInput,
            output: *mut $crate::OrderingOutput,
            error: *mut *mut ::std::ffi::c_char,
        ) -> i32 {
            // SAFETY: the host upholds the ABI contract for the pointers.
            unsafe { $crate::glue::order_via($order, input, output, error) }
        }

        static __SHRINK_MORPH_DESCRIPTOR: $crate::PluginDescriptor = $crate::PluginDescriptor {
            abi_version: $crate::ABI_VERSION,
            kind: $crate::KIND_ORDERING,
            name: concat!($name, "\0").as_ptr().cast(),
            plugin_version: concat!($version, "\0").as_ptr().cast(),
            description: concat!($description, "\0").as_ptr().cast(),
            generate: None,
            free_curves: None,
            order: Some(__shrink_morph_order),
            free_ordering: Some($crate::glue::free_ordering),
            free_error: Some($crate::glue::free_error),
            generate_layers: None,
        };

        /// The plugin's descriptor, as exported by its shared library.
        pub fn descriptor() -> &'static $crate::PluginDescriptor {
            &__SHRINK_MORPH_DESCRIPTOR
        }
    };
}

/// Exports a descriptor function under [`ENTRY_SYMBOL`]. Use it once, in a `cdylib` crate
/// only: two of these linked into one binary would define the symbol twice, which is why the
/// built-in plugin crates keep it out of their `rlib`s.
///
/// ```ignore
/// shrink_morph_plugin_api::export_plugin!(shrink_morph_raster::descriptor);
/// ```
#[macro_export]
macro_rules! export_plugin {
    ($descriptor:path) => {
        /// Entry point the host looks up with `dlsym`.
        #[unsafe(no_mangle)]
        pub extern "C" fn shrink_morph_plugin_descriptor() -> *const $crate::PluginDescriptor {
            let descriptor: &'static $crate::PluginDescriptor = $descriptor();
            descriptor
        }
    };
}
