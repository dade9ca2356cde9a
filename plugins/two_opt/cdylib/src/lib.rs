//! The `2opt` ordering plugin (METHOD.md §7) as a shared library: exports the entry symbol
//! around the descriptor of the `shrink-morph-two-opt` crate, which the host also links in.

shrink_morph_plugin_api::export_plugin!(shrink_morph_two_opt::descriptor);
