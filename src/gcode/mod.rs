//! gcode (stage not built yet).
