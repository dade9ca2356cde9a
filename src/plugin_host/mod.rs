//! plugin_host (stage not built yet).
