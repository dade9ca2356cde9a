//! The `stripes` trajectory plugin as a shared library: exports the entry symbol around the
//! descriptor of the `shrink-morph-stripes` crate, which the host also links in as a built-in.

shrink_morph_plugin_api::export_plugin!(shrink_morph_stripes::plugin::descriptor);
