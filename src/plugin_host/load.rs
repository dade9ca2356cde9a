//! Finding and opening plugin libraries, and checking their descriptors before anything else
//! is called (part of the plugin host, METHOD.md §6–7).

use std::ffi::{c_char, CStr};
use std::path::{Path, PathBuf};

use shrink_morph_plugin_api::{
    EntryFn, FreeCurvesFn, FreeErrorFn, FreeOrderingFn, GenerateFn, OrderFn, PluginDescriptor,
    ABI_VERSION, ENTRY_SYMBOL, KIND_ORDERING, KIND_TRAJECTORY, OLDEST_ABI_VERSION,
};

use super::errors::RefusalReason;
use super::{Plugin, PluginInfo, PluginKind, PluginOrigin};

/// Files of `dir` with the platform's shared-library extension, sorted by name so that the
/// first of two duplicates is well defined. An unreadable directory yields nothing.
pub(super) fn library_files(dir: &Path) -> Vec<PathBuf> {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return Vec::new();
    };
    let mut files: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.is_file()
                && p.extension()
                    .is_some_and(|ext| ext == std::env::consts::DLL_EXTENSION)
        })
        .collect();
    files.sort();
    files
}

/// Opens the library at `path` and validates its descriptor; the reason of a refusal.
pub(super) fn load_library(path: &Path) -> Result<Plugin, RefusalReason> {
    // SAFETY: loading a library runs its initializers; that is what installing a plugin
    // means, and the user chose the directories searched.
    let library = unsafe { libloading::Library::new(path) }
        .map_err(|e| RefusalReason::NotLoadable(e.to_string()))?;
    let descriptor_ptr = {
        // SAFETY: the symbol is declared by the ABI with this signature.
        let entry = unsafe { library.get::<EntryFn>(ENTRY_SYMBOL.as_bytes()) }
            .map_err(|_| RefusalReason::NoEntryPoint)?;
        // SAFETY: the entry point takes no argument and returns a static pointer.
        unsafe { entry() }
    };
    if descriptor_ptr.is_null() {
        return Err(RefusalReason::NullDescriptor);
    }
    // SAFETY: the ABI guarantees the first field is the u32 ABI version, whatever the version;
    // nothing else is read before it matches.
    let abi_version = unsafe { descriptor_ptr.cast::<u32>().read() };
    // The descriptor lives as long as the library, which is never unloaded once accepted.
    let descriptor: &'static PluginDescriptor = match abi_version {
        // SAFETY: non-null, version checked, static per the ABI.
        ABI_VERSION => unsafe { &*descriptor_ptr },
        // SAFETY: as above, in the layout of version 1.
        OLDEST_ABI_VERSION => upgrade(unsafe { &*descriptor_ptr.cast::<DescriptorV1>() }),
        other => return Err(RefusalReason::AbiVersion(other)),
    };
    // SAFETY: same descriptor.
    let info = unsafe { read_descriptor(descriptor, PluginOrigin::File(path.to_path_buf())) }?;
    std::mem::forget(library);
    Ok(Plugin { info, descriptor })
}

/// The descriptor of ABI version 1: version 2's without `generate_layers`.
#[repr(C)]
struct DescriptorV1 {
    abi_version: u32,
    kind: u32,
    name: *const c_char,
    plugin_version: *const c_char,
    description: *const c_char,
    generate: Option<GenerateFn>,
    free_curves: Option<FreeCurvesFn>,
    order: Option<OrderFn>,
    free_ordering: Option<FreeOrderingFn>,
    free_error: Option<FreeErrorFn>,
}

/// A version-1 descriptor in the current layout, without `generate_layers`. Allocated once
/// per loaded library and kept, like the library, until the process exits.
fn upgrade(old: &DescriptorV1) -> &'static PluginDescriptor {
    Box::leak(Box::new(PluginDescriptor {
        abi_version: old.abi_version,
        kind: old.kind,
        name: old.name,
        plugin_version: old.plugin_version,
        description: old.description,
        generate: old.generate,
        free_curves: old.free_curves,
        order: old.order,
        free_ordering: old.free_ordering,
        free_error: old.free_error,
        generate_layers: None,
    }))
}

/// Reads and checks a descriptor whose ABI version is supported.
///
/// # Safety
/// `descriptor` points to a descriptor in the current layout whose strings are null or
/// NUL-terminated.
pub(super) unsafe fn read_descriptor(
    descriptor: &PluginDescriptor,
    origin: PluginOrigin,
) -> Result<PluginInfo, RefusalReason> {
    let kind = match descriptor.kind {
        KIND_TRAJECTORY => PluginKind::Trajectory,
        KIND_ORDERING => PluginKind::Ordering,
        other => return Err(RefusalReason::UnknownKind(other)),
    };
    // SAFETY: per this function's contract.
    let name = unsafe { c_string(descriptor.name) }.ok_or(RefusalReason::NoName)?;
    let name_ok = !name.is_empty()
        && name.len() <= 64
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'));
    if !name_ok {
        return Err(RefusalReason::BadName(name));
    }
    // SAFETY: per this function's contract.
    let plugin_version = unsafe { c_string(descriptor.plugin_version) }
        .ok_or_else(|| RefusalReason::NoVersion(name.clone()))?;
    // SAFETY: per this function's contract.
    let description = unsafe { c_string(descriptor.description) }.unwrap_or_default();
    let complete = match kind {
        PluginKind::Trajectory => descriptor.generate.is_some() && descriptor.free_curves.is_some(),
        PluginKind::Ordering => descriptor.order.is_some() && descriptor.free_ordering.is_some(),
    };
    if !complete || descriptor.free_error.is_none() {
        return Err(RefusalReason::Incomplete { kind, name });
    }
    Ok(PluginInfo {
        name,
        kind,
        abi_version: descriptor.abi_version,
        plugin_version,
        description,
        origin,
    })
}

/// A NUL-terminated string from a plugin, `None` if null; invalid UTF-8 is replaced.
///
/// # Safety
/// `ptr` is null or NUL-terminated.
pub(super) unsafe fn c_string(ptr: *const c_char) -> Option<String> {
    if ptr.is_null() {
        return None;
    }
    // SAFETY: per this function's contract.
    Some(
        unsafe { CStr::from_ptr(ptr) }
            .to_string_lossy()
            .into_owned(),
    )
}
