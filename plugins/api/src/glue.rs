//! Glue between the C ABI and safe Rust plugin functions, used by the macros of this crate:
//! converts raw inputs to slices, runs the plugin function with panics caught, and hands
//! outputs back as boxed slices that only this same copy of the code frees.

use std::cell::{Cell, RefCell};
use std::ffi::{c_char, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Once;

use crate::{
    CurvesOutput, Ordering, OrderingFn, OrderingInput, OrderingOutput, OrderingRequest,
    PluginError, TrajectoryFn, TrajectoryInput, TrajectoryLayersFn, TrajectoryRequest,
    STATUS_ERROR, STATUS_OK,
};

thread_local! {
    // Depth of plugin calls on this thread: panics raised inside are reported through the
    // error message instead of being printed by the panic hook.
    static PLUGIN_CALL_DEPTH: Cell<u32> = const { Cell::new(0) };
    // Message and location of the last panic caught inside a plugin call on this thread.
    static CAUGHT_PANIC: RefCell<Option<String>> = const { RefCell::new(None) };
}

static INSTALL_HOOK: Once = Once::new();

/// Wraps the current panic hook so that panics inside plugin calls are recorded silently
/// (a user must never see a panic message) and all other panics behave as before.
fn install_quiet_panic_hook() {
    INSTALL_HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if PLUGIN_CALL_DEPTH.with(|depth| depth.get()) > 0 {
                let payload = info.payload();
                let text = payload
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| payload.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "unknown panic payload".to_string());
                let location = info
                    .location()
                    .map(|l| format!(" at {}:{}", l.file(), l.line()))
                    .unwrap_or_default();
                CAUGHT_PANIC.with(|slot| *slot.borrow_mut() = Some(format!("{text}{location}")));
            } else {
                previous(info);
            }
        }));
    });
}

/// Runs `body` with panics caught; a panic becomes [`PluginError::Panicked`].
fn run_guarded<T>(body: impl FnOnce() -> Result<T, PluginError>) -> Result<T, PluginError> {
    install_quiet_panic_hook();
    PLUGIN_CALL_DEPTH.with(|depth| depth.set(depth.get() + 1));
    let outcome = catch_unwind(AssertUnwindSafe(body));
    PLUGIN_CALL_DEPTH.with(|depth| depth.set(depth.get() - 1));
    match outcome {
        Ok(result) => result,
        Err(_) => {
            let message = CAUGHT_PANIC
                .with(|slot| slot.borrow_mut().take())
                .unwrap_or_else(|| "unknown panic".to_string());
            Err(PluginError::Panicked(message))
        }
    }
}

/// Writes the message of `failure` (its `Display`, the ABI's error text) into `*error` as a
/// string that [`free_error`] releases.
///
/// # Safety
/// `error` is null or valid for writing one pointer.
unsafe fn set_error(error: *mut *mut c_char, failure: &PluginError) {
    if error.is_null() {
        return;
    }
    let cleaned = failure.to_string().replace('\0', " ");
    let owned = CString::new(cleaned).unwrap_or_default();
    // SAFETY: checked non-null above; the caller guarantees it is writable.
    unsafe { *error = owned.into_raw() };
}

/// A slice from a raw pointer, tolerating null when `len` is 0.
///
/// # Safety
/// When `len > 0`, `ptr` points to `len` initialized values living during the call.
unsafe fn slice_or_empty<'a, T>(ptr: *const T, len: usize) -> Result<&'a [T], PluginError> {
    if len == 0 {
        return Ok(&[]);
    }
    if ptr.is_null() {
        return Err(PluginError::InvalidRequest(
            "null array with a non-zero length in the input".to_string(),
        ));
    }
    // SAFETY: the caller guarantees `len` valid values at `ptr`.
    Ok(unsafe { std::slice::from_raw_parts(ptr, len) })
}

/// The options string, empty when null.
///
/// # Safety
/// `options` is null or a NUL-terminated string living during the call.
unsafe fn options_str<'a>(options: *const c_char) -> Result<&'a str, PluginError> {
    if options.is_null() {
        return Ok("");
    }
    // SAFETY: the caller guarantees a NUL-terminated string.
    unsafe { CStr::from_ptr(options) }.to_str().map_err(|_| {
        PluginError::InvalidRequest("the options string is not valid UTF-8".to_string())
    })
}

/// Moves a vector's content to the C side as a raw pointer to a boxed slice.
fn leak_slice<T>(values: Vec<T>) -> *mut T {
    Box::into_raw(values.into_boxed_slice()).cast::<T>()
}

/// Takes back a boxed slice produced by [`leak_slice`].
///
/// # Safety
/// `ptr` and `len` come unchanged from one call of [`leak_slice`] (or `ptr` is null).
unsafe fn drop_slice<T>(ptr: *mut T, len: usize) {
    if !ptr.is_null() {
        // SAFETY: reconstructs exactly the box that `leak_slice` released.
        drop(unsafe { Box::from_raw(std::ptr::slice_from_raw_parts_mut(ptr, len)) });
    }
}

/// The safe request of one raw trajectory input, its face indices checked.
///
/// # Safety
/// The pointers of `raw` follow the ABI and live during the call.
unsafe fn trajectory_request<'a>(
    raw: &'a TrajectoryInput,
) -> Result<TrajectoryRequest<'a>, PluginError> {
    let n = raw.vertex_count;
    // SAFETY: lengths as documented on `TrajectoryInput`.
    let request = unsafe {
        TrajectoryRequest {
            vertices: slice_or_empty(raw.vertices_xy.cast::<[f64; 2]>(), n)?,
            faces: slice_or_empty(raw.faces.cast::<[u32; 3]>(), raw.face_count)?,
            field_angle_rad: slice_or_empty(raw.field_angle_rad, n)?,
            spacing_mm: raw.spacing_mm,
            layer_index: raw.layer_index,
            layer_count: raw.layer_count,
            layer_height_mm: raw.layer_height_mm,
            layer_z_mm: raw.layer_z_mm,
            options: options_str(raw.options)?,
            seed: raw.seed,
        }
    };
    if let Some(face) = request
        .faces
        .iter()
        .find(|f| f.iter().any(|&v| v as usize >= n))
    {
        return Err(PluginError::InvalidRequest(format!(
            "face {face:?} refers to a vertex beyond {n}"
        )));
    }
    Ok(request)
}

/// One layer's curves in the ABI's layout, released by [`free_curves`].
fn curves_output(curves: &[Vec<[f64; 2]>]) -> CurvesOutput {
    let mut offsets = Vec::with_capacity(curves.len() + 1);
    let mut points = Vec::with_capacity(2 * curves.iter().map(Vec::len).sum::<usize>());
    offsets.push(0);
    for curve in curves {
        for p in curve {
            points.extend_from_slice(p);
        }
        offsets.push(points.len() / 2);
    }
    CurvesOutput {
        curve_count: curves.len(),
        point_count: points.len() / 2,
        offsets: leak_slice(offsets),
        points_xy: leak_slice(points),
    }
}

/// Runs a safe trajectory function behind the C entry point `generate`.
///
/// # Safety
/// The pointers follow the ABI: `input` valid for reading, `output` and `error` for writing.
pub unsafe fn generate_via(
    generate: TrajectoryFn,
    input: *const TrajectoryInput,
    output: *mut CurvesOutput,
    error: *mut *mut c_char,
) -> i32 {
    let result = run_guarded(|| {
        if input.is_null() || output.is_null() {
            return Err(PluginError::InvalidRequest(
                "null input or output pointer".to_string(),
            ));
        }
        // SAFETY: non-null and valid per the ABI.
        generate(&unsafe { trajectory_request(&*input) }?)
    });
    match result {
        Ok(curves) => {
            // SAFETY: checked non-null inside `run_guarded` (an error is returned otherwise).
            unsafe { *output = curves_output(&curves) };
            STATUS_OK
        }
        Err(failure) => {
            // SAFETY: `error` is null or writable per the ABI.
            unsafe { set_error(error, &failure) };
            STATUS_ERROR
        }
    }
}

/// Runs a safe all-layers function behind the C entry point `generate_layers`; fills every
/// output or none.
///
/// # Safety
/// The pointers follow the ABI: `inputs` valid for reading `count` inputs, `outputs` for
/// writing `count` outputs, `error` for writing.
pub unsafe fn generate_layers_via(
    generate_layers: TrajectoryLayersFn,
    inputs: *const TrajectoryInput,
    count: usize,
    outputs: *mut CurvesOutput,
    error: *mut *mut c_char,
) -> i32 {
    let result = run_guarded(|| {
        if inputs.is_null() || outputs.is_null() {
            return Err(PluginError::InvalidRequest(
                "null inputs or outputs pointer".to_string(),
            ));
        }
        // SAFETY: non-null, `count` inputs per the ABI.
        let raw = unsafe { std::slice::from_raw_parts(inputs, count) };
        let mut requests = Vec::with_capacity(count);
        for input in raw {
            // SAFETY: each input follows the ABI.
            requests.push(unsafe { trajectory_request(input) }?);
        }
        let layers = generate_layers(&requests)?;
        if layers.len() != count {
            return Err(PluginError::Failed(format!(
                "the plugin returned {} layers for {count}",
                layers.len()
            )));
        }
        Ok(layers)
    });
    match result {
        Ok(layers) => {
            for (i, curves) in layers.iter().enumerate() {
                // SAFETY: checked non-null inside `run_guarded`; `count` outputs per the ABI.
                unsafe { *outputs.add(i) = curves_output(curves) };
            }
            STATUS_OK
        }
        Err(failure) => {
            // SAFETY: `error` is null or writable per the ABI.
            unsafe { set_error(error, &failure) };
            STATUS_ERROR
        }
    }
}

/// Runs a safe ordering function behind the C entry point `order`.
///
/// # Safety
/// As [`generate_via`].
pub unsafe fn order_via(
    order: OrderingFn,
    input: *const OrderingInput,
    output: *mut OrderingOutput,
    error: *mut *mut c_char,
) -> i32 {
    let result = run_guarded(|| {
        if input.is_null() || output.is_null() {
            return Err(PluginError::InvalidRequest(
                "null input or output pointer".to_string(),
            ));
        }
        // SAFETY: non-null and valid per the ABI.
        let raw = unsafe { &*input };
        // SAFETY: lengths as documented on `OrderingInput`.
        let request = unsafe {
            OrderingRequest {
                offsets: if raw.curve_count == 0 && raw.offsets.is_null() {
                    &[0]
                } else {
                    slice_or_empty(raw.offsets, raw.curve_count + 1)?
                },
                points: slice_or_empty(raw.points_xy.cast::<[f64; 2]>(), raw.point_count)?,
                start: raw.start_xy,
                options: options_str(raw.options)?,
                seed: raw.seed,
            }
        };
        let well_formed = request.offsets[0] == 0
            && request.offsets.windows(2).all(|w| w[0] < w[1])
            && *request.offsets.last().unwrap_or(&0) == request.points.len();
        if !well_formed {
            return Err(PluginError::InvalidRequest(
                "curve offsets are not increasing from 0 to the point count".to_string(),
            ));
        }
        let ordering: Ordering = order(&request)?;
        if ordering.order.len() != raw.curve_count || ordering.reversed.len() != raw.curve_count {
            return Err(PluginError::Failed(format!(
                "the plugin ordered {} curves (reversal flags for {}) instead of {}",
                ordering.order.len(),
                ordering.reversed.len(),
                raw.curve_count
            )));
        }
        Ok(ordering)
    });
    match result {
        Ok(ordering) => {
            let filled = OrderingOutput {
                count: ordering.order.len(),
                order: leak_slice(ordering.order),
                reversed: leak_slice(ordering.reversed.into_iter().map(u8::from).collect()),
            };
            // SAFETY: checked non-null inside `run_guarded`.
            unsafe { *output = filled };
            STATUS_OK
        }
        Err(failure) => {
            // SAFETY: `error` is null or writable per the ABI.
            unsafe { set_error(error, &failure) };
            STATUS_ERROR
        }
    }
}

/// `free_curves` of Rust trajectory plugins.
///
/// # Safety
/// `output` is null or was filled by [`generate_via`] of this same library and not modified.
pub unsafe extern "C" fn free_curves(output: *mut CurvesOutput) {
    if output.is_null() {
        return;
    }
    // SAFETY: filled by `generate_via`, so the arrays are boxed slices of these lengths.
    unsafe {
        let out = &mut *output;
        drop_slice(out.offsets, out.curve_count + 1);
        drop_slice(out.points_xy, 2 * out.point_count);
        *out = CurvesOutput::empty();
    }
}

/// `free_ordering` of Rust ordering plugins.
///
/// # Safety
/// `output` is null or was filled by [`order_via`] of this same library and not modified.
pub unsafe extern "C" fn free_ordering(output: *mut OrderingOutput) {
    if output.is_null() {
        return;
    }
    // SAFETY: filled by `order_via`, so both arrays are boxed slices of `count` entries.
    unsafe {
        let out = &mut *output;
        drop_slice(out.order, out.count);
        drop_slice(out.reversed, out.count);
        *out = OrderingOutput::empty();
    }
}

/// `free_error` of Rust plugins.
///
/// # Safety
/// `message` is null or was set by this library's glue.
pub unsafe extern "C" fn free_error(message: *mut c_char) {
    if !message.is_null() {
        // SAFETY: produced by `CString::into_raw` in `set_error`.
        drop(unsafe { CString::from_raw(message) });
    }
}
