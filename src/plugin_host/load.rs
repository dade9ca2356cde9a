//! Finding and opening plugin libraries, and checking their descriptors before anything else
//! is called (part of the plugin host, METHOD.md §6–7).

use std::ffi::{c_char, CStr};
use std::path::{Path, PathBuf};

use shrink_morph_plugin_api::{
    EntryFn, PluginDescriptor, ABI_VERSION, ENTRY_SYMBOL, KIND_ORDERING, KIND_TRAJECTORY,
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
    if abi_version != ABI_VERSION {
        return Err(RefusalReason::AbiVersion(abi_version));
    }
    // The descriptor lives as long as the library, which is never unloaded once accepted.
    // SAFETY: non-null, version checked, static per the ABI.
    let descriptor: &'static PluginDescriptor = unsafe { &*descriptor_ptr };
    // SAFETY: same descriptor.
    let info = unsafe { read_descriptor(descriptor, PluginOrigin::File(path.to_path_buf())) }?;
    std::mem::forget(library);
    Ok(Plugin { info, descriptor })
}

/// Reads and checks a descriptor whose ABI version already matches.
///
/// # Safety
/// `descriptor` points to a descriptor of the current ABI whose strings are null or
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
