//! The `raster` trajectory plugin (METHOD.md §6) as a shared library: exports the entry
//! symbol around the descriptor of the `shrink-morph-raster` crate, which the host also links
//! in as a built-in.

shrink_morph_plugin_api::export_plugin!(shrink_morph_raster::descriptor);
