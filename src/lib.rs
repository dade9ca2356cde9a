//! shrink-morph: from a freeform shell to G-code for a flat PLA plate that morphs into it.
//!
//! Start at [`design`]: a [`design::DesignConfig`] and [`design::compute`] give the plate,
//! [`design::print_paths`] its paths and as-printed shape, [`design::write_print_files`] the
//! G-code. The `shrink-morph` executable is the command line built on it; [`numerics`] holds the shared sparse
//! machinery.
//!
//! Data flows one way, one module per stage (METHOD.md has the method; docs/method.md where we depart from it):
//! [`mesh`] → [`flatten`] (plate and θ1) → [`simulate`] (predicted shape) → [`inverse`] (θ2)
//! → [`toolpaths`] (curves per layer, through [`plugin_host`]) → [`gcode`] (printer output);
//! [`as_printed`] predicts the shape the printed curves take (from the paths, by [`simulate`]),
//! with [`profiles`] supplying printer and material settings, [`formats`] the files of
//! CONTRACT.md, [`report`] the page that shows a design (`report.html`), [`slicer`] the post-processing integration (binary G-code files through [`bgcode`]) and [`calibrate`] the material fit.

pub mod as_printed;
pub mod bgcode;
pub mod calibrate;
pub mod design;
pub mod error;
pub mod flatten;
pub mod formats;
pub mod gcode;
pub mod inverse;
pub mod mesh;
pub mod numerics;
pub mod plugin_host;
mod pool;
pub mod profiles;
pub mod report;
pub mod simulate;
pub mod slicer;
pub mod toolpaths;

pub use design::{
    compute, print_paths, write_outputs, write_print_files, ConfigError, Design, DesignConfig,
    Layers, Observer, PathConfig, Silent,
};
pub use error::{Error, Result};
pub use pool::on_pool_thread;
pub use profiles::{load_material, load_printer, Material, Printer};
