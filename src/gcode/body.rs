//! The body of a print: every layer's moves, without start and end G-code (METHOD.md §8).
//!
//! Owns extrusion (E = flow · width · height · length / (π d²/4)), absolute or relative E
//! with `G92 E0` resets, retraction with z-hop on long travels only, fan and temperature
//! changes, the comments G-code viewers read (PrusaSlicer's `;LAYER_CHANGE`, `;Z:`,
//! `;HEIGHT:`, `;TYPE:`, `;WIDTH:`; Cura's `;LAYER:`), progress commands and the per-layer
//! statistics with the time estimate. [`write_body`] is also what slicer post-processing
//! wraps in the slicer's own start and end G-code, with its E mode, start E and retraction.

use super::estimate::MotionEstimator;
use super::flavor;
use super::format::{num, push_num};
use crate::formats::report::LayerReport;
use crate::profiles::{Firmware, Material, Printer};
use crate::{Error, Result};

/// How E values are written.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EMode {
    /// `M82`: E is a position; reset with `G92 E0`.
    Absolute,
    /// `M83`: E is the distance of each move.
    Relative,
}

impl EMode {
    /// The command that selects this mode, with a comment (the same on every firmware).
    fn command(self) -> &'static str {
        match self {
            EMode::Absolute => "M82 ; absolute extrusion distances",
            EMode::Relative => "M83 ; relative extrusion distances",
        }
    }
}

/// Retraction on travels.
#[derive(Debug, Clone, PartialEq)]
pub struct RetractionSetup {
    /// Filament pulled back before a long travel (mm); 0 disables retraction.
    pub length_mm: f64,
    /// Retraction and prime speed (mm/s).
    pub speed_mm_s: f64,
    /// Nozzle lift during a retracted travel (mm).
    pub z_hop_mm: f64,
    /// Travels up to this length are made without retraction (mm).
    pub min_travel_mm: f64,
    /// Retract with `G10`/`G11` (firmware retraction, configured with `M207`) rather than
    /// with `G1 E` moves.
    pub firmware_retraction: bool,
}

/// Everything the body needs to know about machine and material; built from the profiles by
/// [`BodySettings::from_profiles`], adjustable by callers (slicer post-processing).
#[derive(Debug, Clone, PartialEq)]
pub struct BodySettings {
    /// Firmware flavor (acceleration, pressure advance and progress commands).
    pub firmware: Firmware,
    /// E mode.
    pub e_mode: EMode,
    /// E position of the firmware when the body starts (absolute mode; mm).
    pub start_e_mm: f64,
    /// In absolute mode, reset E with `G92 E0` at each layer change (keeps E small, which
    /// firmware storing positions in single precision needs).
    pub reset_e_each_layer: bool,
    /// Retraction on travels.
    pub retraction: RetractionSetup,
    /// Extrusion width (mm), the path spacing.
    pub extrusion_width_mm: f64,
    /// Extrusion multiplier.
    pub flow: f64,
    /// Filament diameter (mm).
    pub filament_diameter_mm: f64,
    /// Extrusion speed on the first layer (mm/s).
    pub first_layer_speed_mm_s: f64,
    /// Extrusion speed on the other layers (mm/s).
    pub print_speed_mm_s: f64,
    /// Travel speed (mm/s).
    pub travel_speed_mm_s: f64,
    /// Z speed (mm/s).
    pub z_speed_mm_s: f64,
    /// Acceleration of extruding moves (mm/s²).
    pub print_accel_mm_s2: f64,
    /// Acceleration of travels, Z and E-only moves (mm/s²).
    pub travel_accel_mm_s2: f64,
    /// Pressure advance value of the flavor; 0 leaves the printer's setting alone.
    pub pressure_advance: f64,
    /// Fan speed after the first layers (0–100 %).
    pub fan_speed_percent: f64,
    /// Number of bottom layers with the fan off.
    pub fan_off_first_layers: u32,
    /// Nozzle temperature of the first layer (°C), set by the start G-code.
    pub first_layer_nozzle_temperature_c: f64,
    /// Nozzle temperature from the second layer on (°C).
    pub nozzle_temperature_c: f64,
    /// Write progress commands (`M73`, Klipper's print-stats layers).
    pub progress: bool,
    /// Filament the G-code before the body left retracted (mm), primed back after the
    /// first travel (Cura retracts at the end of its start G-code).
    pub start_retracted_mm: f64,
    /// Write machine set-up commands: accelerations, pressure advance, firmware retraction
    /// (`M207`). Slicer post-processing leaves what the slicer's G-code and the firmware set
    /// alone (the accelerations still drive the time estimate).
    pub set_machine_config: bool,
}

impl BodySettings {
    /// Settings from a printer and a material profile.
    pub fn from_profiles(printer: &Printer, material: &Material) -> Self {
        let e_mode = if printer.extruder.relative_e {
            EMode::Relative
        } else {
            EMode::Absolute
        };
        BodySettings {
            firmware: printer.firmware,
            e_mode,
            start_e_mm: 0.0,
            reset_e_each_layer: true,
            retraction: RetractionSetup {
                length_mm: printer.retraction.length_mm,
                speed_mm_s: printer.retraction.speed_mm_s,
                z_hop_mm: printer.retraction.z_hop_mm,
                min_travel_mm: printer.retraction.min_travel_mm,
                firmware_retraction: flavor::uses_firmware_retraction(printer.firmware),
            },
            extrusion_width_mm: material.print.path_spacing_mm,
            flow: material.print.flow,
            filament_diameter_mm: printer.extruder.filament_diameter_mm,
            first_layer_speed_mm_s: printer.speeds.first_layer_mm_s,
            print_speed_mm_s: printer.speeds.print_mm_s,
            travel_speed_mm_s: printer.speeds.travel_mm_s,
            z_speed_mm_s: printer.speeds.z_mm_s,
            print_accel_mm_s2: printer.acceleration.print_mm_s2,
            travel_accel_mm_s2: printer.acceleration.travel_mm_s2,
            pressure_advance: printer.extruder.pressure_advance,
            fan_speed_percent: printer.fan.speed_percent,
            fan_off_first_layers: printer.fan.off_first_layers,
            first_layer_nozzle_temperature_c: material.print.first_layer_nozzle_temperature_c,
            nozzle_temperature_c: material.print.nozzle_temperature_c,
            progress: true,
            start_retracted_mm: 0.0,
            set_machine_config: true,
        }
    }

    /// Filament length fed per mm of path at layer height `height_mm`:
    /// flow · width · height / (π d²/4).
    pub fn extrusion_per_mm(&self, height_mm: f64) -> f64 {
        self.flow * self.extrusion_width_mm * height_mm
            / filament_area_mm2(self.filament_diameter_mm)
    }

    fn check(&self) -> Result<()> {
        let positive = [
            ("extrusion width", self.extrusion_width_mm),
            ("flow", self.flow),
            ("filament diameter", self.filament_diameter_mm),
            ("first-layer speed", self.first_layer_speed_mm_s),
            ("print speed", self.print_speed_mm_s),
            ("travel speed", self.travel_speed_mm_s),
            ("Z speed", self.z_speed_mm_s),
            ("print acceleration", self.print_accel_mm_s2),
            ("travel acceleration", self.travel_accel_mm_s2),
            ("retraction speed", self.retraction.speed_mm_s),
        ];
        for (what, value) in positive {
            if !(value.is_finite() && value > 0.0) {
                return Err(Error::usage(format!(
                    "G-code {what} must be a positive number, got {value}"
                )));
            }
        }
        let non_negative = [
            ("retraction length", self.retraction.length_mm),
            ("z-hop", self.retraction.z_hop_mm),
            (
                "minimum travel for retraction",
                self.retraction.min_travel_mm,
            ),
            ("pressure advance", self.pressure_advance),
            ("start E", self.start_e_mm.abs()),
            ("start retraction", self.start_retracted_mm),
        ];
        for (what, value) in non_negative {
            if !(value.is_finite() && value >= 0.0) {
                return Err(Error::usage(format!(
                    "G-code {what} must be zero or positive, got {value}"
                )));
            }
        }
        Ok(())
    }
}

/// Cross-section of the filament (mm²).
pub fn filament_area_mm2(diameter_mm: f64) -> f64 {
    std::f64::consts::PI * diameter_mm * diameter_mm / 4.0
}

/// What a print is made of, in bed coordinates, ready for [`write_body`].
#[derive(Debug, Clone, PartialEq)]
pub struct PrintPlan {
    /// Layers bottom to top.
    pub layers: Vec<PlannedLayer>,
}

/// One layer of a [`PrintPlan`].
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedLayer {
    /// 1-based layer index, as in `paths.json`.
    pub index: u32,
    /// Height of the layer's top, where the nozzle prints (mm).
    pub z_mm: f64,
    /// Thickness of the layer (mm), which sets its extrusion.
    pub height_mm: f64,
    /// Skirt loops printed before the paths, closed polylines (bed mm).
    pub skirt: Vec<Vec<[f64; 2]>>,
    /// Paths in print order and direction (bed mm).
    pub paths: Vec<Vec<[f64; 2]>>,
}

/// The written body and what it measured.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyOutput {
    /// G-code text, one command per line.
    pub text: String,
    /// Per-layer statistics (paths include skirt loops).
    pub layers: Vec<LayerReport>,
    /// Filament fed into the part (mm), retractions excluded.
    pub filament_mm: f64,
    /// Estimated time of the body (s), heating and start/end G-code excluded.
    pub print_time_s: f64,
    /// E position at the end in absolute mode (mm), for G-code that continues after.
    pub end_e_mm: f64,
}

/// PrusaSlicer's feature type names, which its viewer colours.
const TYPE_SKIRT: &str = "Skirt/Brim";
const TYPE_PATHS: &str = "Solid infill";

/// Writes the layers of `plan` with `settings`. Errors on non-finite coordinates, layers not
/// going up, or settings that are not positive numbers.
pub fn write_body(plan: &PrintPlan, settings: &BodySettings) -> Result<BodyOutput> {
    settings.check()?;
    check_plan(plan)?;
    Ok(Emitter::run(plan, settings))
}

fn check_plan(plan: &PrintPlan) -> Result<()> {
    let mut below = 0.0;
    for layer in &plan.layers {
        if !(layer.z_mm.is_finite() && layer.z_mm > below) {
            return Err(Error::usage(format!(
                "layer {} is at z = {} mm, not above the layer below ({} mm)",
                layer.index, layer.z_mm, below
            )));
        }
        if !(layer.height_mm.is_finite() && layer.height_mm > 0.0) {
            return Err(Error::usage(format!(
                "layer {} has an invalid height {} mm",
                layer.index, layer.height_mm
            )));
        }
        below = layer.z_mm;
        let finite = layer
            .skirt
            .iter()
            .chain(&layer.paths)
            .flatten()
            .all(|p| p[0].is_finite() && p[1].is_finite());
        if !finite {
            return Err(Error::usage(format!(
                "layer {} has a non-finite point",
                layer.index
            )));
        }
    }
    Ok(())
}

#[derive(Clone, Copy, PartialEq)]
enum MoveKind {
    Travel,
    Print,
}

struct Emitter<'a> {
    s: &'a BodySettings,
    out: String,
    /// Known XY position (unknown before the first move).
    pos: Option<[f64; 2]>,
    /// Known logical Z (the z-hop of firmware retraction not included).
    z: Option<f64>,
    /// Exact E: the position in absolute mode, the running total in relative mode.
    e_exact: f64,
    feed_mm_min: Option<f64>,
    move_kind: Option<MoveKind>,
    feature: Option<&'static str>,
    estimator: MotionEstimator,
    layer_stats: Vec<LayerReport>,
    filament_mm: f64,
    /// Where progress commands go once the total time is known: byte offset in `out`, the
    /// estimated time there (s) and the 1-based layer number (none at the end).
    progress_marks: Vec<(usize, f64, Option<usize>)>,
    /// Filament still to prime after the first travel (mm).
    pending_prime_mm: f64,
}

impl<'a> Emitter<'a> {
    fn run(plan: &PrintPlan, s: &'a BodySettings) -> BodyOutput {
        let mut em = Emitter {
            s,
            out: String::new(),
            pos: None,
            z: None,
            e_exact: s.start_e_mm,
            feed_mm_min: None,
            move_kind: None,
            feature: None,
            estimator: MotionEstimator::new(),
            layer_stats: Vec::with_capacity(plan.layers.len()),
            filament_mm: 0.0,
            progress_marks: Vec::with_capacity(plan.layers.len() + 1),
            pending_prime_mm: s.start_retracted_mm,
        };
        em.setup(plan.layers.len());
        for (k, layer) in plan.layers.iter().enumerate() {
            em.layer(k, layer);
        }
        em.finish();
        let print_time_s = em.estimator.elapsed_s();
        let text = if s.progress {
            em.with_progress(print_time_s)
        } else {
            std::mem::take(&mut em.out)
        };
        BodyOutput {
            text,
            layers: em.layer_stats,
            filament_mm: em.filament_mm,
            print_time_s,
            end_e_mm: em.e_exact,
        }
    }

    /// The text with the progress commands inserted at their marks: they need the total
    /// time, known only at the end.
    fn with_progress(&mut self, total_s: f64) -> String {
        let mut text = String::with_capacity(self.out.len() + 40 * self.progress_marks.len());
        let mut copied = 0;
        for &(offset, elapsed_s, layer_number) in &self.progress_marks {
            text.push_str(&self.out[copied..offset]);
            copied = offset;
            let (percent, remaining) = match layer_number {
                Some(_) => progress_numbers(elapsed_s, total_s),
                None => (100, 0),
            };
            for cmd in flavor::progress(self.s.firmware, percent, remaining, layer_number) {
                text.push_str(&cmd);
                text.push('\n');
            }
        }
        text.push_str(&self.out[copied..]);
        text
    }

    fn line(&mut self, text: &str) {
        self.out.push_str(text);
        self.out.push('\n');
    }

    fn setup(&mut self, layer_count: usize) {
        let s = self.s;
        self.line(s.e_mode.command());
        if s.e_mode == EMode::Relative || s.reset_e_each_layer {
            self.reset_e();
        }
        if let Some(cmd) =
            flavor::acceleration_setup(s.firmware, s.print_accel_mm_s2, s.travel_accel_mm_s2)
                .filter(|_| s.set_machine_config)
        {
            self.line(&cmd);
        }
        if let Some(cmd) = flavor::pressure_advance(s.firmware, s.pressure_advance)
            .filter(|_| s.set_machine_config)
        {
            self.line(&cmd);
        }
        if self.firmware_retraction() && s.set_machine_config {
            let r = &s.retraction;
            let cmd = flavor::firmware_retraction_setup(r.length_mm, r.speed_mm_s, r.z_hop_mm);
            self.line(&cmd);
        }
        if s.fan_off_first_layers > 0 || s.fan_speed_percent <= 0.0 {
            self.line("M107 ; fan off");
        }
        if let Some(cmd) = flavor::total_layers(s.firmware, layer_count) {
            self.line(&cmd);
        }
    }

    fn firmware_retraction(&self) -> bool {
        self.s.retraction.firmware_retraction && self.s.retraction.length_mm > 0.0
    }

    fn reset_e(&mut self) {
        self.line("G92 E0");
        self.e_exact = 0.0;
    }

    fn layer(&mut self, k: usize, layer: &PlannedLayer) {
        let s = self.s;
        let start_s = self.estimator.elapsed_s();
        self.layer_stats.push(LayerReport {
            index: layer.index,
            z_mm: layer.z_mm,
            ..Default::default()
        });
        self.line(";LAYER_CHANGE");
        let z_line = format!(";Z:{}", num(layer.z_mm, 3));
        self.line(&z_line);
        let height_line = format!(";HEIGHT:{}", num(layer.height_mm, 3));
        self.line(&height_line);
        let cura_layer = format!(";LAYER:{k}");
        self.line(&cura_layer);
        self.progress_marks
            .push((self.out.len(), start_s, Some(k + 1)));
        if s.e_mode == EMode::Absolute && s.reset_e_each_layer && k > 0 {
            self.reset_e();
        }
        if k == s.fan_off_first_layers as usize && s.fan_speed_percent > 0.0 {
            let pwm = (s.fan_speed_percent / 100.0 * 255.0).round();
            let cmd = format!("M106 S{} ; fan on", num(pwm, 0));
            self.line(&cmd);
        }
        if k == 1 && (s.nozzle_temperature_c - s.first_layer_nozzle_temperature_c).abs() > 1e-9 {
            let cmd = format!(
                "M104 S{} ; nozzle temperature after the first layer",
                num(s.nozzle_temperature_c, 1)
            );
            self.line(&cmd);
        }
        // Viewers need the feature type again after a layer change.
        self.feature = None;
        let speed = if k == 0 {
            s.first_layer_speed_mm_s
        } else {
            s.print_speed_mm_s
        };
        let e_per_mm = s.extrusion_per_mm(layer.height_mm);
        for skirt_loop in &layer.skirt {
            let rotated = start_nearest(skirt_loop, self.pos);
            self.extrude_path(&rotated, layer.z_mm, speed, e_per_mm, TYPE_SKIRT);
        }
        for path in &layer.paths {
            self.extrude_path(path, layer.z_mm, speed, e_per_mm, TYPE_PATHS);
        }
    }

    fn finish(&mut self) {
        // Leave the nozzle retracted and lifted, as slicers do before the end G-code.
        if self.s.retraction.length_mm > 0.0 {
            self.retract();
        }
        if !self.firmware_retraction() && self.s.retraction.z_hop_mm > 0.0 {
            if let Some(z) = self.z {
                self.z_move(z + self.s.retraction.z_hop_mm);
            }
        }
        let end_s = self.estimator.elapsed_s();
        self.progress_marks.push((self.out.len(), end_s, None));
    }

    fn stats(&mut self) -> &mut LayerReport {
        if self.layer_stats.is_empty() {
            self.layer_stats.push(LayerReport::default());
        }
        let last = self.layer_stats.len() - 1;
        &mut self.layer_stats[last]
    }

    /// Appends ` F…` when the feed rate changes, else nothing (F is modal).
    fn push_feed(&mut self, speed_mm_s: f64) {
        let f = (speed_mm_s * 60.0).round();
        if self.feed_mm_min != Some(f) {
            self.feed_mm_min = Some(f);
            self.out.push_str(" F");
            push_num(&mut self.out, f, 0);
        }
    }

    /// Moves E by `delta_mm` and appends the E word for the current mode. Relative steps
    /// are differences of rounded positions, so they add up to the rounded total.
    fn push_e(&mut self, delta_mm: f64) {
        let before = round_e(self.e_exact);
        self.e_exact += delta_mm;
        let after = round_e(self.e_exact);
        let value = match self.s.e_mode {
            EMode::Absolute => after,
            EMode::Relative => after - before,
        };
        self.out.push_str(" E");
        push_num(&mut self.out, value, 5);
    }

    /// Appends ` X… Y…`.
    fn push_xy(&mut self, p: [f64; 2]) {
        self.out.push_str(" X");
        push_num(&mut self.out, p[0], 3);
        self.out.push_str(" Y");
        push_num(&mut self.out, p[1], 3);
    }

    fn set_move_kind(&mut self, kind: MoveKind) {
        if self.move_kind == Some(kind) {
            return;
        }
        self.move_kind = Some(kind);
        let accel = match kind {
            MoveKind::Travel => self.s.travel_accel_mm_s2,
            MoveKind::Print => self.s.print_accel_mm_s2,
        };
        if let Some(cmd) = flavor::acceleration_switch(self.s.firmware, accel)
            .filter(|_| self.s.set_machine_config)
        {
            self.line(&cmd);
        }
    }

    fn retract(&mut self) {
        let r = self.s.retraction.clone();
        if self.firmware_retraction() {
            self.line("G10 ; retract");
            // The firmware lifts by its z-hop as part of the retraction.
            self.estimator.isolated_move(
                r.z_hop_mm,
                self.s.z_speed_mm_s,
                self.s.travel_accel_mm_s2,
            );
        } else {
            self.out.push_str("G1");
            self.push_e(-r.length_mm);
            self.push_feed(r.speed_mm_s);
            self.line(" ; retract");
        }
        self.estimator
            .isolated_move(r.length_mm, r.speed_mm_s, self.s.travel_accel_mm_s2);
        self.stats().retractions += 1;
    }

    fn unretract(&mut self) {
        let r = self.s.retraction.clone();
        if self.firmware_retraction() {
            self.line("G11 ; unretract");
            self.estimator.isolated_move(
                r.z_hop_mm,
                self.s.z_speed_mm_s,
                self.s.travel_accel_mm_s2,
            );
        } else {
            self.out.push_str("G1");
            self.push_e(r.length_mm);
            self.push_feed(r.speed_mm_s);
            self.line(" ; unretract");
        }
        self.estimator
            .isolated_move(r.length_mm, r.speed_mm_s, self.s.travel_accel_mm_s2);
    }

    fn z_move(&mut self, z: f64) {
        let dz = self.z.map_or(z, |cur| (z - cur).abs());
        self.out.push_str("G1 Z");
        push_num(&mut self.out, z, 3);
        self.push_feed(self.s.z_speed_mm_s);
        self.out.push('\n');
        self.estimator
            .isolated_move(dz, self.s.z_speed_mm_s, self.s.travel_accel_mm_s2);
        self.z = Some(z);
    }

    fn z_differs(&self, z: f64) -> bool {
        self.z.is_none_or(|cur| (cur - z).abs() > 1e-9)
    }

    fn travel_xy(&mut self, target: [f64; 2]) {
        self.set_move_kind(MoveKind::Travel);
        self.out.push_str("G1");
        self.push_xy(target);
        self.push_feed(self.s.travel_speed_mm_s);
        self.out.push('\n');
        if let Some(from) = self.pos {
            self.estimator.xy_move(
                from,
                target,
                self.s.travel_speed_mm_s,
                self.s.travel_accel_mm_s2,
            );
            let d = distance(from, target);
            self.stats().travel_mm += d;
        }
        self.pos = Some(target);
    }

    /// Goes to `target` at height `z`: retracted and lifted when the travel is longer than
    /// the profile's threshold (or from an unknown position), straight otherwise.
    fn travel_to(&mut self, target: [f64; 2], z: f64) {
        let r = self.s.retraction.clone();
        let d = self.pos.map(|p| distance(p, target));
        let long = d.is_none_or(|d| d > r.min_travel_mm);
        // Retraction and Z moves run at the travel acceleration too.
        self.set_move_kind(MoveKind::Travel);
        // Filament the start G-code left retracted is not retracted again, only primed.
        let retract = r.length_mm > 0.0 && self.pending_prime_mm <= 0.0;
        if long && (r.length_mm > 0.0 || r.z_hop_mm > 0.0) {
            if retract {
                self.retract();
            }
            let manual_hop = !self.firmware_retraction() && r.z_hop_mm > 0.0;
            if manual_hop {
                let lift = self.z.map_or(z, |cur| cur.max(z)) + r.z_hop_mm;
                self.z_move(lift);
            } else if self.z_differs(z) {
                self.z_move(z);
            }
            self.travel_xy(target);
            if manual_hop {
                self.z_move(z);
            }
            if retract {
                self.unretract();
            }
        } else {
            if self.z_differs(z) {
                self.z_move(z);
            }
            if d.is_none_or(|d| d > 1e-9) {
                self.travel_xy(target);
            }
        }
        if self.pending_prime_mm > 0.0 {
            let prime_mm = std::mem::take(&mut self.pending_prime_mm);
            self.out.push_str("G1");
            self.push_e(prime_mm);
            self.push_feed(r.speed_mm_s);
            self.line(" ; prime what the start G-code retracted");
            self.estimator
                .isolated_move(prime_mm, r.speed_mm_s, self.s.travel_accel_mm_s2);
        }
    }

    fn extrude_path(
        &mut self,
        path: &[[f64; 2]],
        z: f64,
        speed_mm_s: f64,
        e_per_mm: f64,
        feature: &'static str,
    ) {
        // Points on the grid the text is written in, so E matches the lengths the printer
        // moves; zero-length pieces would be commands without motion.
        let mut points: Vec<[f64; 2]> = Vec::with_capacity(path.len());
        for &p in path {
            let p = snap(p);
            if points.last().is_none_or(|&q| distance(q, p) > 1e-9) {
                points.push(p);
            }
        }
        if points.len() < 2 {
            return;
        }
        self.travel_to(points[0], z);
        if self.feature != Some(feature) {
            self.feature = Some(feature);
            let type_line = format!(";TYPE:{feature}");
            self.line(&type_line);
            let width_line = format!(";WIDTH:{}", num(self.s.extrusion_width_mm, 3));
            self.line(&width_line);
        }
        self.set_move_kind(MoveKind::Print);
        let mut from = points[0];
        for &to in &points[1..] {
            let length = distance(from, to);
            self.out.push_str("G1");
            self.push_xy(to);
            self.push_e(e_per_mm * length);
            self.push_feed(speed_mm_s);
            self.out.push('\n');
            self.estimator
                .xy_move(from, to, speed_mm_s, self.s.print_accel_mm_s2);
            self.filament_mm += e_per_mm * length;
            self.stats().print_mm += length;
            from = to;
        }
        self.stats().paths += 1;
        self.pos = Some(from);
    }
}

/// Coordinates are written with 3 decimals (µm).
fn snap(p: [f64; 2]) -> [f64; 2] {
    [(p[0] * 1e3).round() / 1e3, (p[1] * 1e3).round() / 1e3]
}

/// E values are written with 5 decimals; positions are rounded the same way.
fn round_e(e: f64) -> f64 {
    (e * 1e5).round() / 1e5
}

fn distance(a: [f64; 2], b: [f64; 2]) -> f64 {
    (b[0] - a[0]).hypot(b[1] - a[1])
}

/// Percentage done and whole minutes left at `elapsed_s` of `total_s`.
fn progress_numbers(elapsed_s: f64, total_s: f64) -> (u32, u32) {
    if total_s <= 0.0 {
        return (0, 0);
    }
    let percent = (100.0 * elapsed_s / total_s).floor().clamp(0.0, 100.0) as u32;
    let remaining = ((total_s - elapsed_s).max(0.0) / 60.0).ceil() as u32;
    (percent, remaining)
}

/// A closed loop rotated to start at its vertex nearest `from`, to shorten the travel to it.
fn start_nearest(closed_loop: &[[f64; 2]], from: Option<[f64; 2]>) -> Vec<[f64; 2]> {
    let Some(from) = from else {
        return closed_loop.to_vec();
    };
    let is_closed = closed_loop.len() > 2 && closed_loop.first() == closed_loop.last();
    if !is_closed {
        return closed_loop.to_vec();
    }
    let ring = &closed_loop[..closed_loop.len() - 1];
    let start = ring
        .iter()
        .enumerate()
        .min_by(|a, b| distance(*a.1, from).total_cmp(&distance(*b.1, from)))
        .map_or(0, |(i, _)| i);
    let mut rotated: Vec<[f64; 2]> = ring[start..]
        .iter()
        .chain(&ring[..start])
        .copied()
        .collect();
    rotated.push(ring[start]);
    rotated
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::profiles::{load_material, load_printer};

    fn line_plan(lengths_mm: &[f64], gaps_mm: &[f64]) -> PrintPlan {
        // Paths along x at y = 0, each starting `gap` after the previous one ended.
        let mut paths = Vec::new();
        let mut x = 10.0;
        for (i, &len) in lengths_mm.iter().enumerate() {
            if i > 0 {
                x += gaps_mm[i - 1];
            }
            paths.push(vec![[x, 10.0], [x + len, 10.0]]);
            x += len;
        }
        PrintPlan {
            layers: vec![PlannedLayer {
                index: 1,
                z_mm: 0.08,
                height_mm: 0.08,
                skirt: vec![],
                paths,
            }],
        }
    }

    fn settings() -> BodySettings {
        BodySettings::from_profiles(
            &load_printer("cr10s-pro").unwrap(),
            &load_material("polymax-pla-grey").unwrap(),
        )
    }

    #[test]
    fn extrusion_is_width_times_height_over_filament_area() {
        let s = settings();
        let expected = 1.0 * 0.4 * 0.08 / (std::f64::consts::PI * 1.75 * 1.75 / 4.0);
        assert!((s.extrusion_per_mm(0.08) - expected).abs() < 1e-15);
        let body = write_body(&line_plan(&[10.0], &[]), &s).unwrap();
        assert!((body.filament_mm - 10.0 * expected).abs() < 1e-12);
        // Absolute E: the only extruding line ends at the rounded total.
        assert!(body.text.contains(&format!("E{}", num(10.0 * expected, 5))));
    }

    #[test]
    fn filament_left_retracted_is_primed_once_not_retracted_again() {
        let mut s = settings();
        s.start_retracted_mm = 6.0;
        let body = write_body(&line_plan(&[5.0, 5.0], &[3.0]), &s).unwrap();
        let lines: Vec<&str> = body.text.lines().collect();
        let first_extrusion = lines
            .iter()
            .position(|l| l.starts_with("G1 X") && l.contains(" E"))
            .unwrap();
        let before: Vec<&&str> = lines[..first_extrusion]
            .iter()
            .filter(|l| l.starts_with("G1") && l.contains(" E"))
            .collect();
        // One E move before the first extrusion: the prime of the 6 mm, no retraction.
        assert_eq!(before.len(), 1, "{before:?}");
        assert!(before[0].starts_with("G1 E6 "), "{}", before[0]);
        // Later travels retract and unretract as usual.
        assert_eq!(body.text.matches("; unretract").count(), 1);
        assert_eq!(body.text.matches("; prime").count(), 1);
    }

    #[test]
    fn machine_set_up_can_be_left_to_the_slicer() {
        let plan = line_plan(&[5.0], &[]);
        let mut s = settings();
        s.pressure_advance = 0.05;
        s.retraction.firmware_retraction = true;
        let text = write_body(&plan, &s).unwrap().text;
        for cmd in ["M204", "M900", "M207", "G10"] {
            assert!(text.contains(cmd), "{cmd} missing");
        }
        s.set_machine_config = false;
        let text = write_body(&plan, &s).unwrap().text;
        for cmd in ["M204", "M900", "M207"] {
            assert!(!text.contains(cmd), "{cmd} written");
        }
        // Firmware retraction itself is still used, as configured in the firmware.
        assert!(text.contains("G10"));
        s.firmware = Firmware::Klipper;
        let text = write_body(&plan, &s).unwrap().text;
        assert!(!text.contains("M204") && !text.contains("SET_PRESSURE_ADVANCE"));
    }

    #[test]
    fn retracts_only_beyond_the_threshold() {
        let s = settings(); // cr10s-pro: 2 mm threshold
        let body = write_body(&line_plan(&[5.0, 5.0, 5.0], &[1.9, 2.1]), &s).unwrap();
        // Initial travel from an unknown position, the 2.1 mm travel, and the final one.
        assert_eq!(body.layers[0].retractions, 3);
        assert!((body.layers[0].travel_mm - 4.0).abs() < 1e-12);
        assert_eq!(body.text.matches("; retract").count(), 3);
        assert_eq!(body.text.matches("; unretract").count(), 2);
    }

    #[test]
    fn relative_steps_add_up_to_the_absolute_total() {
        let mut s = settings();
        let plan = line_plan(&[3.3333, 7.1, 0.77, 12.0], &[0.3, 5.0, 0.1]);
        let absolute = write_body(&plan, &s).unwrap();
        s.e_mode = EMode::Relative;
        let relative = write_body(&plan, &s).unwrap();
        assert!((absolute.filament_mm - relative.filament_mm).abs() < 1e-12);
        let sum_e = |text: &str, relative: bool| {
            let mut total = 0.0;
            let mut last = 0.0;
            for line in text
                .lines()
                .filter(|l| l.starts_with("G1") && !l.contains("retract"))
            {
                if let Some(e) = line.split_whitespace().find_map(|w| w.strip_prefix('E')) {
                    let e: f64 = e.parse().unwrap();
                    if relative {
                        total += e;
                    } else {
                        total += e - last;
                        last = e;
                    }
                }
            }
            total
        };
        let abs_total = sum_e(&absolute.text, false);
        let rel_total = sum_e(&relative.text, true);
        // Retract/unretract pairs are skipped and cancel out in absolute mode.
        assert!(
            (abs_total - absolute.filament_mm).abs() < 1e-5,
            "{abs_total} vs {}",
            absolute.filament_mm
        );
        assert!(
            (rel_total - relative.filament_mm).abs() < 2e-5,
            "{rel_total}"
        );
    }

    #[test]
    fn absolute_e_can_continue_from_a_slicer_position() {
        let mut s = settings();
        s.start_e_mm = 100.0;
        s.reset_e_each_layer = false;
        s.progress = false;
        let body = write_body(&line_plan(&[10.0], &[]), &s).unwrap();
        assert!(!body.text.contains("G92") && !body.text.contains("M73"));
        assert!(
            body.text.contains("G1 E94 F3600 ; retract"),
            "{}",
            body.text
        );
        let expected_end = 100.0 + body.filament_mm - s.retraction.length_mm;
        assert!((body.end_e_mm - expected_end).abs() < 1e-12);
        // Firmware retraction leaves E alone.
        s.retraction.firmware_retraction = true;
        let body = write_body(&line_plan(&[10.0], &[]), &s).unwrap();
        assert!(body.text.contains("G10 ; retract") && !body.text.contains("G1 E94"));
        assert!((body.end_e_mm - (100.0 + body.filament_mm)).abs() < 1e-12);
    }

    #[test]
    fn progress_numbers_count_down() {
        assert_eq!(progress_numbers(0.0, 600.0), (0, 10));
        assert_eq!(progress_numbers(300.0, 600.0), (50, 5));
        assert_eq!(progress_numbers(600.0, 600.0), (100, 0));
        assert_eq!(progress_numbers(0.0, 0.0), (0, 0));
    }

    #[test]
    fn skirt_starts_near_the_nozzle() {
        let ring = vec![
            [0.0, 0.0],
            [10.0, 0.0],
            [10.0, 10.0],
            [0.0, 10.0],
            [0.0, 0.0],
        ];
        let rotated = start_nearest(&ring, Some([9.0, 11.0]));
        assert_eq!(rotated.first(), Some(&[10.0, 10.0]));
        assert_eq!(rotated.first(), rotated.last());
        assert_eq!(rotated.len(), ring.len());
    }

    #[test]
    fn rejects_layers_not_going_up_and_bad_settings() {
        let mut plan = line_plan(&[1.0], &[]);
        plan.layers.push(plan.layers[0].clone());
        assert!(
            matches!(write_body(&plan, &settings()), Err(Error::Usage(m)) if m.contains("not above"))
        );
        let mut s = settings();
        s.print_speed_mm_s = f64::NAN;
        assert!(
            matches!(write_body(&line_plan(&[1.0], &[]), &s), Err(Error::Usage(m)) if m.contains("print speed"))
        );
    }
}
