//! Slicer post-processing (CONTRACT.md `post-process`; METHOD.md §8): the user slices a flat
//! placeholder plate with their printer, filament and start/end G-code, and shrink-morph
//! replaces the placeholder's toolpaths with the morphing plate's, keeping everything else
//! the slicer wrote.
//!
//! [`layout`] finds the parts of the file (PrusaSlicer, SuperSlicer, OrcaSlicer, Bambu
//! Studio, Cura) and interprets the G-code the slicer wrote; [`settings`] maps the slicer's
//! configuration onto printer and material settings; [`rewrite`] assembles the new file,
//! with our layers in the file's markers (`markers`) and labelled as the placeholder was
//! (`labels`). [`Prepared`] is the whole stage in two steps, so every refusal about the
//! file happens before the design computation starts.

mod labels;
pub(crate) mod layout;
mod markers;
pub(crate) mod rewrite;
pub(crate) mod settings;

pub use layout::{MachineState, SlicedFile, Slicer};
pub use settings::{SlicerConfig, SlicerSetup};

use crate::formats::PathsFile;
use crate::gcode::{self, BodySettings, EMode, GcodeOptions, Placement};
use crate::profiles::{Material, Printer};
use crate::{Error, Result};
use std::path::{Path, PathBuf};

/// Key of the start-G-code line naming the target: `; shrink-morph target = shell.obj`.
pub const TARGET_KEY: &str = "; shrink-morph target";

/// A slicer file read and understood, ready for the morphing plate's layers.
#[derive(Debug, Clone)]
pub struct Prepared<'a> {
    /// The file's parts.
    pub file: SlicedFile<'a>,
    /// Settings taken from the slicer.
    pub setup: SlicerSetup,
    /// Machine state after the start G-code.
    pub start: MachineState,
    /// Machine state where the end G-code starts (after the placeholder's toolpaths).
    pub end: MachineState,
    /// The configuration read.
    pub config: SlicerConfig,
    path: PathBuf,
}

/// The new file and what it holds.
#[derive(Debug, Clone)]
pub struct Rewritten {
    /// The whole new file.
    pub text: String,
    /// Statistics of the new print.
    pub stats: rewrite::PrintStats,
    /// Warnings for the user (also written into the file as comments).
    pub warnings: Vec<String>,
}

impl<'a> Prepared<'a> {
    /// Reads the slicer's file `text` (from `path`) with the post-processor's environment
    /// `env` (`SLIC3R_*` variables), on top of the printer and material profiles.
    pub fn new(
        path: &Path,
        text: &'a str,
        env: &[(String, String)],
        printer: Printer,
        material: Material,
    ) -> Result<Self> {
        let file = SlicedFile::parse(path, text)?;
        let config = SlicerConfig::read(file.slicer, text, env);
        let start = layout::scan(file.prefix(), MachineState::default());
        let end = layout::scan(file.body(), start.continued());
        let setup = settings::apply(path, &file, &config, &start, &end, printer, material)?;
        Ok(Prepared {
            file,
            setup,
            start,
            end,
            config,
            path: path.to_path_buf(),
        })
    }

    /// The target named by a `; shrink-morph target = …` line of the start G-code, as
    /// written (a leading `~/` is the caller's to expand).
    pub fn target_from_gcode(&self) -> Option<PathBuf> {
        self.file.prefix().lines().find_map(|l| {
            let rest = l.trim().strip_prefix(TARGET_KEY)?.trim_start();
            let value = rest.strip_prefix('=')?.trim().trim_matches('"');
            if value.is_empty() {
                return None;
            }
            Some(PathBuf::from(value))
        })
    }

    /// Where the plate goes: the centre of the placeholder's toolpaths (skirt excluded),
    /// so the plate is printed where the user placed the placeholder.
    pub fn placeholder_center_mm(&self) -> Option<[f64; 2]> {
        let (lo, hi) = self.end.print_bbox?;
        Some([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1])])
    }

    /// The new file with `paths` (ordered layers in plate coordinates) in place of the
    /// placeholder's toolpaths. `plate_outline` bounds the plate (for the skirt);
    /// `options` carries names for the comments; placement and skirt come from the slicer.
    pub fn rewrite(
        &self,
        paths: &PathsFile,
        plate_outline: &[[f64; 2]],
        options: &GcodeOptions,
        notes: &[String],
    ) -> Result<Rewritten> {
        let setup = &self.setup;
        let mut options = options.clone();
        options.center_mm = self.placeholder_center_mm();
        if let Some((loops, distance)) = setup.skirt {
            options.skirt_loops = loops;
            options.skirt_distance_mm = distance;
        }
        let (plan, placement) = gcode::plan_print(
            paths,
            plate_outline,
            &setup.printer,
            &setup.material,
            &options,
        )
        .map_err(|e| {
            Error::input(
                &self.path,
                format!("the morphing plate cannot replace the placeholder: {e}"),
            )
        })?;
        let body = gcode::write_body(&plan, &self.body_settings())?;
        let mut warnings = setup.warnings.clone();
        let (body_text, labels) = self.layers_text(&body.text, &plan, &mut warnings);
        let top_z = plan.layers.last().map_or(0.0, |l| l.z_mm);
        self.warn_about_size(top_z, &placement, &mut warnings);
        let stats = self.stats(&plan, &body, &placement, top_z);
        let text = self.file_text(notes, &warnings, &body_text, labels.as_ref(), &stats);
        Ok(Rewritten {
            text,
            stats,
            warnings,
        })
    }

    /// The profiles' body settings in the machine state the start G-code leaves: its E
    /// mode and retraction, no machine configuration of our own (the slicer's start G-code
    /// set it), and the slicer's choice of firmware retraction.
    fn body_settings(&self) -> BodySettings {
        let setup = &self.setup;
        let mut body_settings = BodySettings::from_profiles(&setup.printer, &setup.material);
        body_settings.e_mode = if self.start.relative_e {
            EMode::Relative
        } else {
            EMode::Absolute
        };
        body_settings.start_retracted_mm = self.start.retracted_mm;
        body_settings.set_machine_config = false;
        if let Some(fw) = setup.firmware_retraction {
            body_settings.retraction.firmware_retraction = fw;
        }
        body_settings
    }

    /// Warns when the plate (its top at `top_z`) is thicker or larger than the
    /// placeholder the end G-code and the user's placement were made for.
    fn warn_about_size(&self, top_z: f64, placement: &Placement, warnings: &mut Vec<String>) {
        if let Some(slicer_top) = self.end.max_print_z_mm {
            if top_z > slicer_top + 0.5 * self.setup.material.print.layer_height_mm {
                warnings.push(format!(
                    "the morphing plate is {} mm thick, the placeholder {} mm: the end G-code's moves were computed for the placeholder",
                    crate::gcode::format::num(top_z, 3),
                    crate::gcode::format::num(slicer_top, 3)
                ));
            }
        }
        if let Some((lo, hi)) = self.end.print_bbox {
            let size = [hi[0] - lo[0], hi[1] - lo[1]];
            let plate = placement.plate_size_mm;
            if plate[0] > size[0] + 10.0 || plate[1] > size[1] + 10.0 {
                warnings.push(format!(
                    "the morphing plate ({} x {} mm) is larger than the placeholder ({} x {} mm): check its place on the bed",
                    crate::gcode::format::num(plate[0], 1),
                    crate::gcode::format::num(plate[1], 1),
                    crate::gcode::format::num(size[0], 1),
                    crate::gcode::format::num(size[1], 1)
                ));
            }
        }
    }

    /// Statistics of the new print, for the header and end comments the slicer wrote.
    fn stats(
        &self,
        plan: &gcode::PrintPlan,
        body: &gcode::BodyOutput,
        placement: &Placement,
        top_z: f64,
    ) -> rewrite::PrintStats {
        let setup = &self.setup;
        let area = gcode::body::filament_area_mm2(setup.printer.extruder.filament_diameter_mm);
        let filament_cm3 = body.filament_mm * area / 1000.0;
        let area_box = placement.print_area;
        rewrite::PrintStats {
            layers: plan.layers.len(),
            print_time_s: body.print_time_s,
            filament_mm: body.filament_mm,
            filament_cm3,
            filament_g: filament_cm3 * setup.material.print.density_g_cm3,
            extent_mm: (
                [area_box.min[0], area_box.min[1], plan.layers[0].z_mm],
                [area_box.max[0], area_box.max[1], top_z],
            ),
        }
    }

    /// The whole new file: the slicer's prefix with our statistics (and label definitions),
    /// our block with `notes`, what was taken from the slicer and `warnings` before
    /// `body_text`, then the slicer's suffix; in the file's line ending.
    fn file_text(
        &self,
        notes: &[String],
        warnings: &[String],
        body_text: &str,
        labels: Option<&Labelled>,
        stats: &rewrite::PrintStats,
    ) -> String {
        let mut all_notes: Vec<String> = notes.to_vec();
        all_notes.push(format!(
            "from {}: {}",
            self.file.slicer.name(),
            self.setup.applied.join(", ")
        ));
        all_notes.extend(warnings.iter().map(|w| format!("warning: {w}")));
        let restore_e = (!self.start.relative_e).then_some(self.end.e_mm);
        let block = rewrite::our_block(&all_notes, body_text, restore_e);
        let newline = self.file.newline;
        let mut text = rewrite::rewrite_prefix(&self.file, stats);
        if let Some(l) = labels {
            text = l.labels.rewrite_definitions(&text, &l.outline);
        }
        if !text.is_empty() && !text.ends_with('\n') {
            text.push_str(newline);
        }
        text.push_str(&rewrite::with_newlines(&block, newline));
        text.push_str(&rewrite::rewrite_suffix(
            &self.file,
            stats,
            self.config.number("filament_cost"),
        ));
        text
    }
}

/// The placeholder's labels and our plate's outline on the bed, for the header's
/// definitions.
struct Labelled {
    labels: labels::Labels,
    outline: Vec<[f64; 2]>,
}

impl Prepared<'_> {
    /// Our layers as they go into the file: the slicer's layer-change templates filled in
    /// (a warning when they cannot be), wrapped in the placeholder's object labels, with
    /// the file's markers. Also the labels and the plate's outline on the bed (the convex
    /// hull of its paths) for the header's definitions, when the placeholder had labels.
    fn layers_text(
        &self,
        body: &str,
        plan: &gcode::PrintPlan,
        warnings: &mut Vec<String>,
    ) -> (String, Option<Labelled>) {
        let setup = &self.setup;
        let layer_z: Vec<f64> = plan.layers.iter().map(|l| l.z_mm).collect();
        let templates = rewrite::LayerTemplates {
            texts: [&setup.before_layer_gcode, &setup.layer_gcode]
                .into_iter()
                .flatten()
                .cloned()
                .collect(),
            on_first_layer: !self.file.skips_first_layer_templates(),
        };
        let mut text = match rewrite::insert_layer_templates(body, &templates, &layer_z) {
            Ok(text) => text,
            Err(first_line) => {
                warnings.push(format!(
                    "the slicer's layer-change G-code (`{first_line}` …) uses placeholders shrink-morph cannot fill: left out"
                ));
                body.to_string()
            }
        };
        let labels = labels::Labels::find(self.file.body()).map(|labels| {
            text = labels.wrap_layers(&text);
            let points: Vec<[f64; 2]> = plan
                .layers
                .iter()
                .flat_map(|l| l.paths.iter().flatten().copied())
                .collect();
            Labelled {
                outline: gcode::geometry::convex_hull(&points),
                labels,
            }
        });
        let layer_progress = self.file.body().lines().any(|l| l.starts_with("M73 L"));
        let file = &self.file;
        let text = markers::for_file(&text, file.slicer, file.markers, layer_progress);
        (text, labels)
    }
}
