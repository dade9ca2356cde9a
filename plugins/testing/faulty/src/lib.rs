//! A deliberately misbehaving ordering plugin `faulty-order`, loaded by the host's tests to
//! check that every kind of bad result is refused with a clear error (plugin host, METHOD.md
//! §7). Option `fault`: `panic`, `duplicate` (a curve twice), `out_of_range` (an index past
//! the end), `short` (one curve missing), `error` (a plain error message) or `none` (identity
//! order, correct).

use shrink_morph_plugin_api::{Options, Ordering, OrderingRequest, PluginError};

shrink_morph_plugin_api::ordering_plugin! {
    name: "faulty-order",
    version: "0.0.1",
    description: "test plugin: misbehaves as option fault= says",
    order: order,
}

shrink_morph_plugin_api::export_plugin!(descriptor);

/// Returns the fault the options ask for.
pub fn order(request: &OrderingRequest<'_>) -> Result<Ordering, PluginError> {
    let options = Options::parse(request.options, &["fault"])?;
    let n = request.curve_count();
    let mut ordering = Ordering {
        order: (0..n).collect(),
        reversed: vec![false; n],
    };
    match options.get("fault").unwrap_or("none") {
        "panic" => panic!("faulty-order was asked to panic"),
        "duplicate" if n >= 2 => ordering.order[1] = ordering.order[0],
        "out_of_range" if n >= 1 => ordering.order[0] = n + 7,
        "short" if n >= 1 => {
            ordering.order.pop();
        }
        "error" => return Err(PluginError::Failed("asked to fail".to_string())),
        "none" => {}
        other => {
            return Err(PluginError::InvalidRequest(format!(
                "unknown fault `{other}`"
            )))
        }
    }
    Ok(ordering)
}
