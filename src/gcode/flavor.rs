//! What differs between firmware flavors (METHOD.md §8): how acceleration, pressure advance,
//! retraction and progress are commanded on Marlin 2, Klipper and RepRapFirmware.

use super::format::num;
use crate::profiles::Firmware;

/// Accelerations set once for the whole body, where the firmware tells printing from travel
/// moves itself (Marlin and RRF: `M204 P… T…`). Klipper has one acceleration: `None`, and
/// [`acceleration_switch`] sets it per move type.
pub(crate) fn acceleration_setup(
    firmware: Firmware,
    print_mm_s2: f64,
    travel_mm_s2: f64,
) -> Option<String> {
    match firmware {
        Firmware::Marlin2 | Firmware::Reprapfirmware => Some(format!(
            "M204 P{} T{} ; print and travel accelerations",
            num(print_mm_s2, 0),
            num(travel_mm_s2, 0)
        )),
        Firmware::Klipper => None,
    }
}

/// Acceleration command before a change between printing and travelling, on firmware with a
/// single acceleration (Klipper's `M204 S`).
pub(crate) fn acceleration_switch(firmware: Firmware, accel_mm_s2: f64) -> Option<String> {
    match firmware {
        Firmware::Klipper => Some(format!("M204 S{}", num(accel_mm_s2, 0))),
        Firmware::Marlin2 | Firmware::Reprapfirmware => None,
    }
}

/// Pressure (linear) advance command; nothing when the profile's value is 0 so the
/// printer's own setting stays.
pub(crate) fn pressure_advance(firmware: Firmware, value: f64) -> Option<String> {
    if value <= 0.0 {
        return None;
    }
    let v = num(value, 4);
    Some(match firmware {
        Firmware::Marlin2 => format!("M900 K{v} ; linear advance"),
        Firmware::Klipper => format!("SET_PRESSURE_ADVANCE ADVANCE={v}"),
        Firmware::Reprapfirmware => format!("M572 D0 S{v} ; pressure advance"),
    })
}

/// Whether the flavor retracts with firmware retraction (`G10`/`G11`, configured by
/// `M207`) rather than with `G1 E` moves. RRF does it natively; Klipper needs an optional
/// config section and Marlin a build option, so they get `G1 E` moves.
pub(crate) fn uses_firmware_retraction(firmware: Firmware) -> bool {
    firmware == Firmware::Reprapfirmware
}

/// `M207` configuring firmware retraction (length, speed, z-hop).
pub(crate) fn firmware_retraction_setup(length_mm: f64, speed_mm_s: f64, z_hop_mm: f64) -> String {
    format!(
        "M207 S{} F{} Z{} ; firmware retraction",
        num(length_mm, 3),
        num(speed_mm_s * 60.0, 0),
        num(z_hop_mm, 3)
    )
}

/// Commands announcing the layer count at the start of the body.
pub(crate) fn total_layers(firmware: Firmware, layer_count: usize) -> Option<String> {
    match firmware {
        Firmware::Klipper => Some(format!("SET_PRINT_STATS_INFO TOTAL_LAYER={layer_count}")),
        Firmware::Marlin2 | Firmware::Reprapfirmware => None,
    }
}

/// Progress commands at the start of a layer (`layer_number` is 1-based).
pub(crate) fn progress(
    firmware: Firmware,
    percent: u32,
    remaining_min: u32,
    layer_number: Option<usize>,
) -> Vec<String> {
    match firmware {
        // Marlin 2 and RRF take the percentage and the remaining minutes.
        Firmware::Marlin2 | Firmware::Reprapfirmware => {
            vec![format!("M73 P{percent} R{remaining_min}")]
        }
        // Klipper's M73 takes the percentage; layer numbers go to print_stats.
        Firmware::Klipper => {
            let mut lines = vec![format!("M73 P{percent}")];
            if let Some(n) = layer_number {
                lines.push(format!("SET_PRINT_STATS_INFO CURRENT_LAYER={n}"));
            }
            lines
        }
    }
}

/// The flavor name Cura writes in `;FLAVOR:` (read by printer hosts).
pub(crate) fn cura_flavor(firmware: Firmware) -> &'static str {
    match firmware {
        Firmware::Marlin2 | Firmware::Klipper => "Marlin",
        Firmware::Reprapfirmware => "RepRap (RepRap)",
    }
}

/// Human-readable flavor name for the header.
pub(crate) fn display_name(firmware: Firmware) -> &'static str {
    match firmware {
        Firmware::Marlin2 => "Marlin 2",
        Firmware::Klipper => "Klipper",
        Firmware::Reprapfirmware => "RepRapFirmware",
    }
}
