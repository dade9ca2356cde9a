//! The `greedy` ordering plugin (METHOD.md §7) as a shared library: exports the entry symbol
//! around the descriptor of the `shrink-morph-greedy` crate, which the host also links in.

shrink_morph_plugin_api::export_plugin!(shrink_morph_greedy::descriptor);
