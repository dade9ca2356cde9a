//! What the slicer set up, mapped onto shrink-morph's printer and material settings: the
//! configuration block of PrusaSlicer-family files (`; key = value`), the `SLIC3R_*`
//! environment those slicers give post-processors, and for Cura the header and the machine
//! state the start G-code leaves (observations in `docs/slicers.md`).
//!
//! The slicer's machine settings win over the printer profile (nozzle, filament, bed,
//! retraction, travel speed, E mode, flavor, fan, temperatures, extrusion multiplier); the
//! material profile keeps what its shrinkage constants were measured with (layer count and
//! height, path spacing), and a mismatch is reported as a warning.

use super::layout::{MachineState, SlicedFile, Slicer};
use crate::profiles::{BedOrigin, Firmware, Material, Printer};
use crate::{Error, Result};
use std::collections::BTreeMap;
use std::path::Path;

/// Slicer configuration as key → raw value (PrusaSlicer key names, lower case).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SlicerConfig {
    values: BTreeMap<String, String>,
}

/// Bambu Studio's and OrcaSlicer's names for the keys this module reads, mapped to
/// PrusaSlicer's (both slicers' `PrintConfig.cpp`).
const ORCA_ALIASES: &[(&str, &str)] = &[
    ("nozzle_temperature", "temperature"),
    (
        "nozzle_temperature_initial_layer",
        "first_layer_temperature",
    ),
    ("printable_area", "bed_shape"),
    ("retraction_length", "retract_length"),
    ("retraction_speed", "retract_speed"),
    ("z_hop", "retract_lift"),
    ("retraction_minimum_travel", "retract_before_travel"),
    ("filament_flow_ratio", "extrusion_multiplier"),
    ("fan_max_speed", "max_fan_speed"),
    ("close_fan_the_first_x_layers", "disable_fan_first_layers"),
    ("skirt_loops", "skirts"),
    ("before_layer_change_gcode", "before_layer_gcode"),
    ("layer_change_gcode", "layer_gcode"),
    ("initial_layer_print_height", "first_layer_height"),
    ("use_firmware_retraction", "use_firmware_retraction"),
];

impl SlicerConfig {
    /// The configuration block of a PrusaSlicer, SuperSlicer, OrcaSlicer or Bambu Studio file
    /// (empty for Cura, which writes none), overridden by `SLIC3R_*` variables from `env`.
    pub fn read(slicer: Slicer, text: &str, env: &[(String, String)]) -> Self {
        let mut config = SlicerConfig::default();
        if slicer == Slicer::Cura {
            return config;
        }
        let mut inside = false;
        for line in text.lines() {
            let l = line.trim_end_matches('\r');
            let lower = l.to_ascii_lowercase();
            if lower.ends_with("_config = begin") || l == "; CONFIG_BLOCK_START" {
                inside = true;
                continue;
            }
            if lower.ends_with("_config = end") || l == "; CONFIG_BLOCK_END" {
                inside = false;
                continue;
            }
            if inside {
                if let Some((k, v)) = l.strip_prefix("; ").and_then(|kv| kv.split_once(" = ")) {
                    config.insert(slicer, k.trim(), v);
                }
            }
        }
        for (name, value) in env {
            if let Some(key) = name.strip_prefix("SLIC3R_") {
                if key.starts_with("PP_") {
                    continue;
                }
                config.insert(slicer, &key.to_ascii_lowercase(), value);
            }
        }
        config
    }

    fn insert(&mut self, slicer: Slicer, key: &str, value: &str) {
        let key = if slicer.bambu_keys() {
            ORCA_ALIASES
                .iter()
                .find(|(orca, _)| *orca == key)
                .map_or(key, |(_, prusa)| prusa)
        } else {
            key
        };
        self.values.insert(key.to_string(), value.to_string());
    }

    /// Raw value of `key`.
    pub fn raw(&self, key: &str) -> Option<&str> {
        self.values.get(key).map(String::as_str)
    }

    /// True without any key.
    pub fn is_empty(&self) -> bool {
        self.values.is_empty()
    }

    /// First value of a number key (multi-extruder values are comma separated); `None` when
    /// missing, a percentage or not a number.
    pub fn number(&self, key: &str) -> Option<f64> {
        let raw = self.raw(key)?;
        let first = raw.split(',').next()?.trim();
        first.parse::<f64>().ok().filter(|v| v.is_finite())
    }

    /// A boolean key (`1`/`0`, `true`/`false`).
    pub fn flag(&self, key: &str) -> Option<bool> {
        match self.raw(key)?.split(',').next()?.trim() {
            "1" | "true" => Some(true),
            "0" | "false" => Some(false),
            _ => None,
        }
    }

    /// A G-code template: the stored value with its `\n` escapes turned into newlines.
    pub fn template(&self, key: &str) -> Option<String> {
        let raw = self.raw(key)?;
        let unquoted = raw
            .strip_prefix('"')
            .and_then(|r| r.strip_suffix('"'))
            .unwrap_or(raw);
        let text = unquoted.replace("\\n", "\n");
        (!text.trim().is_empty()).then_some(text)
    }
}

/// Everything the toolpaths take from the slicer.
#[derive(Debug, Clone)]
pub struct SlicerSetup {
    /// The printer profile with the slicer's machine settings applied.
    pub printer: Printer,
    /// The material profile with the slicer's temperatures and extrusion multiplier.
    pub material: Material,
    /// The slicer's skirt: loops and distance (mm).
    pub skirt: Option<(u32, f64)>,
    /// Firmware retraction (`G10`/`G11`) chosen in the slicer.
    pub firmware_retraction: Option<bool>,
    /// Before-layer-change template.
    pub before_layer_gcode: Option<String>,
    /// After-layer-change template.
    pub layer_gcode: Option<String>,
    /// What was taken from the slicer, for the file's comments.
    pub applied: Vec<String>,
    /// Settings that disagree with the material's calibration, or could not be used.
    pub warnings: Vec<String>,
}

/// Maps the slicer's settings onto `printer` and `material`. `start` is the machine state
/// the start G-code leaves; `body` the state after the placeholder's toolpaths (Cura's
/// retraction and travel speed are read from them). Errors name `path`.
pub fn apply(
    path: &Path,
    file: &SlicedFile,
    config: &SlicerConfig,
    start: &MachineState,
    body: &MachineState,
    mut printer: Printer,
    mut material: Material,
) -> Result<SlicerSetup> {
    let mut mapping = Mapping {
        config,
        slicer: file.slicer,
        start,
        body,
        applied: Vec::new(),
        warnings: Vec::new(),
    };
    printer.firmware = firmware(path, file.slicer, file.text, config, printer.firmware)?;
    mapping.note("flavor", format!("{:?}", printer.firmware).to_lowercase());
    printer.extruder.relative_e = start.relative_e;
    mapping.note(
        "E mode",
        if start.relative_e {
            "relative (M83)"
        } else {
            "absolute (M82)"
        }
        .to_string(),
    );
    mapping.extruder(&mut printer);
    mapping.bed(path, &mut printer)?;
    mapping.retraction(&mut printer);
    mapping.travel_fan_and_acceleration(&mut printer);
    mapping.temperatures(&mut material);
    mapping.material(&mut material);
    let skirt = match (config.number("skirts"), config.number("skirt_distance")) {
        (Some(n), d) if n >= 0.0 => Some((n.round() as u32, d.unwrap_or(3.0).max(0.0))),
        _ => None,
    };
    Ok(SlicerSetup {
        printer,
        material,
        skirt,
        firmware_retraction: config.flag("use_firmware_retraction"),
        before_layer_gcode: config.template("before_layer_gcode"),
        layer_gcode: config.template("layer_gcode"),
        applied: mapping.applied,
        warnings: mapping.warnings,
    })
}

/// What the steps of [`apply`] read, and the notes and warnings they collect in the order
/// the file's comments list them.
struct Mapping<'a> {
    config: &'a SlicerConfig,
    slicer: Slicer,
    start: &'a MachineState,
    body: &'a MachineState,
    applied: Vec<String>,
    warnings: Vec<String>,
}

impl Mapping<'_> {
    fn note(&mut self, what: &str, value: String) {
        self.applied.push(format!("{what} {value}"));
    }

    fn positive(&self, key: &str) -> Option<f64> {
        self.config.number(key).filter(|&v| v > 0.0)
    }

    fn non_negative(&self, key: &str) -> Option<f64> {
        self.config.number(key).filter(|&v| v >= 0.0)
    }

    /// Nozzle, layer height limit and filament.
    fn extruder(&mut self, printer: &mut Printer) {
        if let Some(v) = self.positive("nozzle_diameter") {
            printer.extruder.nozzle_diameter_mm = v;
            printer.extruder.max_layer_height_mm = 0.75 * v;
            self.note("nozzle", format!("{v} mm"));
        }
        if let Some(v) = self.positive("max_layer_height") {
            printer.extruder.max_layer_height_mm = v;
        }
        if let Some(v) = self.positive("filament_diameter") {
            printer.extruder.filament_diameter_mm = v;
            self.note("filament", format!("{v} mm"));
        }
    }

    /// Bed size, origin and height; a `bed_shape` that does not parse is an error naming
    /// `path`.
    fn bed(&mut self, path: &Path, printer: &mut Printer) -> Result<()> {
        if let Some(shape) = self.config.raw("bed_shape") {
            let bed = parse_bed_shape(shape).ok_or_else(|| {
                Error::input(
                    path,
                    format!("bed_shape `{shape}` is not a list of XxY points"),
                )
            })?;
            printer.bed.size_x_mm = bed.0[0];
            printer.bed.size_y_mm = bed.0[1];
            printer.bed.origin = bed.1;
            self.note("bed", format!("{} x {} mm", bed.0[0], bed.0[1]));
        }
        if let Some(v) = self.positive("printable_height") {
            printer.bed.max_z_mm = v;
        }
        Ok(())
    }

    /// Retraction; Cura's length and speed come from what its start G-code did.
    fn retraction(&mut self, printer: &mut Printer) {
        let cura = self.slicer == Slicer::Cura;
        if let Some(v) = self.non_negative("retract_length") {
            printer.retraction.length_mm = v;
        } else if cura && self.start.retracted_mm > 0.0 {
            printer.retraction.length_mm = self.start.retracted_mm;
        }
        if let Some(v) = self.positive("retract_speed") {
            printer.retraction.speed_mm_s = v;
        } else if let Some(v) = self.start.retract_speed_mm_s.filter(|_| cura) {
            printer.retraction.speed_mm_s = v;
        }
        if let Some(v) = self.non_negative("retract_lift") {
            printer.retraction.z_hop_mm = v;
        }
        if let Some(v) = self.non_negative("retract_before_travel") {
            printer.retraction.min_travel_mm = v;
        }
        self.note(
            "retraction",
            format!(
                "{} mm at {} mm/s, z-hop {} mm",
                printer.retraction.length_mm,
                printer.retraction.speed_mm_s,
                printer.retraction.z_hop_mm
            ),
        );
    }

    /// Travel speed (Cura's from its toolpaths' travel moves), fan and accelerations.
    fn travel_fan_and_acceleration(&mut self, printer: &mut Printer) {
        let cura = self.slicer == Slicer::Cura;
        if let Some(v) = self.positive("travel_speed") {
            printer.speeds.travel_mm_s = v;
        } else if let Some(&(feed, _)) = self.body.travel_feeds.first().filter(|_| cura) {
            printer.speeds.travel_mm_s = feed / 60.0;
        }
        self.note("travel", format!("{} mm/s", printer.speeds.travel_mm_s));
        let config = self.config;
        let cooling =
            config.flag("cooling").unwrap_or(true) || config.flag("fan_always_on") == Some(true);
        if let Some(v) = self.non_negative("max_fan_speed") {
            printer.fan.speed_percent = if cooling { v.min(100.0) } else { 0.0 };
        }
        if let Some(v) = self.non_negative("disable_fan_first_layers") {
            printer.fan.off_first_layers = v.round() as u32;
        }
        if let Some(a) = self.start.print_accel_mm_s2 {
            printer.acceleration.print_mm_s2 = a;
        }
        if let Some(a) = self.start.travel_accel_mm_s2 {
            printer.acceleration.travel_mm_s2 = a;
        }
    }

    /// Nozzle and bed temperatures: the slicer's, which its start G-code already heated
    /// to; a nozzle far from the one the material was measured at is a warning.
    fn temperatures(&mut self, material: &mut Material) {
        let (config, start) = (self.config, self.start);
        let nozzle = config.number("temperature").or(start.nozzle_temperature_c);
        let first = config
            .number("first_layer_temperature")
            .or(start.nozzle_temperature_c);
        let measured_at = material.print.nozzle_temperature_c;
        if let Some(t) = nozzle.filter(|&t| t > 0.0) {
            material.print.nozzle_temperature_c = t;
            self.note("nozzle temperature", format!("{t} °C"));
        }
        if let Some(t) = first.filter(|&t| t > 0.0) {
            material.print.first_layer_nozzle_temperature_c = t;
        }
        if (material.print.nozzle_temperature_c - measured_at).abs() > 5.0 {
            self.warnings.push(format!(
                "the slicer prints at {} °C but material `{}` was measured at {} °C: its shrinkage may differ",
                material.print.nozzle_temperature_c, material.name, measured_at
            ));
        }
        if let Some(t) = bed_temperature(config).or(start.bed_temperature_c) {
            material.print.bed_temperature_c = t;
        }
    }

    /// Flow and density; the material keeps its layer height, which its shrinkage was
    /// measured with, and a different one in the slicer is a warning.
    fn material(&mut self, material: &mut Material) {
        if let Some(v) = self.positive("extrusion_multiplier") {
            material.print.flow = v;
        }
        if let Some(v) = self.positive("filament_density") {
            material.print.density_g_cm3 = v;
        }
        if let Some(h) = self.positive("layer_height") {
            if (h - material.print.layer_height_mm).abs() > 1e-6 {
                self.warnings.push(format!(
                    "the slicer's layer height is {h} mm; the plate is printed with the material's {} mm, which its shrinkage was measured with",
                    material.print.layer_height_mm
                ));
            }
        }
    }
}

/// Bambu Studio's and OrcaSlicer's plate types (`curr_bed_type`) and the key of each one's
/// bed temperature after the first layer (`PrintConfig.cpp`: `BedType` and its
/// `*_plate_temp` options).
const PLATE_TEMPERATURE_KEYS: &[(&str, &str)] = &[
    ("Cool Plate", "cool_plate_temp"),
    ("Engineering Plate", "eng_plate_temp"),
    ("High Temp Plate", "hot_plate_temp"),
    ("Textured PEI Plate", "textured_plate_temp"),
    ("Textured Cool Plate", "textured_cool_plate_temp"),
    ("Supertack Plate", "supertack_plate_temp"),
];

/// The bed temperature: PrusaSlicer's `bed_temperature`, else the one of the plate type
/// Bambu Studio and OrcaSlicer print on.
fn bed_temperature(config: &SlicerConfig) -> Option<f64> {
    if let Some(t) = config.number("bed_temperature") {
        return Some(t);
    }
    let plate = config.raw("curr_bed_type")?.trim();
    let (_, key) = PLATE_TEMPERATURE_KEYS
        .iter()
        .find(|(name, _)| name.eq_ignore_ascii_case(plate))?;
    config.number(key).filter(|&t| t > 0.0)
}

/// The firmware flavor: PrusaSlicer's `gcode_flavor`, Cura's `;FLAVOR:` header line.
fn firmware(
    path: &Path,
    slicer: Slicer,
    text: &str,
    config: &SlicerConfig,
    default: Firmware,
) -> Result<Firmware> {
    let (name, source) = if slicer == Slicer::Cura {
        match text.lines().find_map(|l| l.trim().strip_prefix(";FLAVOR:")) {
            Some(f) => (f.trim().to_string(), ";FLAVOR:"),
            None => return Ok(default),
        }
    } else {
        match config.raw("gcode_flavor") {
            Some(f) => (f.trim().to_string(), "gcode_flavor"),
            None => return Ok(default),
        }
    };
    match name.to_ascii_lowercase().as_str() {
        "marlin2" | "marlin" | "marlinlegacy" | "marlinfirmware" | "repetier"
        | "reprap (marlin/sprinter)" => Ok(Firmware::Marlin2),
        "klipper" => Ok(Firmware::Klipper),
        "reprapfirmware" | "reprap" | "reprap (reprap)" => Ok(Firmware::Reprapfirmware),
        _ => Err(Error::input(
            path,
            format!(
                "{source} `{name}` is not supported: shrink-morph writes Marlin, Klipper or RepRapFirmware G-code"
            ),
        )),
    }
}

/// Bed size and origin from `bed_shape` (`0x0,300x0,300x300,0x300`): the bounding box of
/// its points, centred origin when it is symmetric about (0, 0).
fn parse_bed_shape(shape: &str) -> Option<([f64; 2], BedOrigin)> {
    let mut lo = [f64::INFINITY; 2];
    let mut hi = [f64::NEG_INFINITY; 2];
    let mut count = 0;
    for point in shape.split(',') {
        let (x, y) = point.trim().split_once('x')?;
        let p = [x.trim().parse::<f64>().ok()?, y.trim().parse::<f64>().ok()?];
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
        count += 1;
    }
    if count < 3 || !(hi[0] > lo[0] && hi[1] > lo[1]) {
        return None;
    }
    let size = [hi[0] - lo[0], hi[1] - lo[1]];
    let centered = (0..2).all(|k| (lo[k] + hi[k]).abs() < 1e-6 * size[k]);
    if centered {
        Some((size, BedOrigin::Center))
    } else {
        // Origin at (or near) a corner: positions from 0 to the far edge.
        Some(([hi[0], hi[1]], BedOrigin::Corner))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bed_shapes() {
        assert_eq!(
            parse_bed_shape("0x0,300x0,300x300,0x300"),
            Some(([300.0, 300.0], BedOrigin::Corner))
        );
        assert_eq!(
            parse_bed_shape("-110x-110,110x-110,110x110,-110x110"),
            Some(([220.0, 220.0], BedOrigin::Center))
        );
        assert_eq!(parse_bed_shape("0x0,300x0"), None);
        assert_eq!(parse_bed_shape("a,b,c"), None);
    }

    #[test]
    fn config_block_env_and_orca_aliases() {
        let text = "G1\n; prusaslicer_config = begin\n; temperature = 200,210\n; layer_gcode = ;AFTER\\n;{layer_z}\n; prusaslicer_config = end\n";
        let env = vec![
            ("SLIC3R_TEMPERATURE".to_string(), "205".to_string()),
            ("SLIC3R_PP_HOST".to_string(), "File".to_string()),
        ];
        let c = SlicerConfig::read(Slicer::PrusaSlicer, text, &env);
        assert_eq!(c.number("temperature"), Some(205.0));
        assert_eq!(
            c.template("layer_gcode").as_deref(),
            Some(";AFTER\n;{layer_z}")
        );
        assert_eq!(c.raw("pp_host"), None);
        let orca =
            "; CONFIG_BLOCK_START\n; nozzle_temperature = 220\n; z_hop = 0.4\n; CONFIG_BLOCK_END\n";
        let c = SlicerConfig::read(Slicer::OrcaSlicer, orca, &[]);
        assert_eq!(c.number("temperature"), Some(220.0));
        assert_eq!(c.number("retract_lift"), Some(0.4));
        // Cura files have no configuration block.
        assert!(SlicerConfig::read(Slicer::Cura, text, &env).is_empty());
    }
}
