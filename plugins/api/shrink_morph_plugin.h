/*
 * shrink_morph_plugin.h - C ABI of shrink-morph trajectory and ordering plugins.
 *
 * The same ABI as the Rust crate `shrink-morph-plugin-api` (plugins/api/src/lib.rs).
 *
 * A plugin is a shared library (.so / .dylib / .dll) that exports
 *
 *     const SmPluginDescriptor *shrink_morph_plugin_descriptor(void);
 *
 * returning a pointer to static data valid as long as the library is loaded. The host
 * searches, in this order: every --plugin-dir, the directories of SHRINK_MORPH_PLUGIN_PATH
 * (separated like PATH), then plugins/ next to the executable; the first file declaring a
 * name wins over later files and over the built-in plugin of that name.
 *
 * Conventions
 *  - Lengths are size_t, coordinates double, in mm, in the plane of the flat plate.
 *  - Faces are 0-based uint32_t vertex triples, counter-clockwise.
 *  - Angles are radians; the direction field is a LINE field: theta and theta + pi are the
 *    same direction.
 *  - Options are one NUL-terminated UTF-8 string of key=value items separated by commas or
 *    whitespace (never NULL, possibly empty). Refuse unknown keys with an error.
 *  - Calls must be deterministic given the input and the seed, and thread-safe: the host
 *    may call a plugin from several threads at once (one layer per thread).
 *
 * Memory ownership
 *  - Inputs belong to the host and are only valid during the call.
 *  - Outputs and error messages are allocated by the plugin and released by the host
 *    calling the plugin's own free_curves / free_ordering / free_error, exactly once, with
 *    the structure unchanged.
 *
 * Results are validated by the host: finite coordinates inside the plate's bounding box
 * (plus a tolerance), at least 2 points per curve, a complete permutation without
 * repetition; anything else is reported as a failure of the plugin.
 */
#ifndef SHRINK_MORPH_PLUGIN_H
#define SHRINK_MORPH_PLUGIN_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

/* Version of this ABI. Version 2 added generate_layers at the end of the descriptor; a host
 * of version 2 still loads version-1 descriptors (without it) and refuses any other value. */
#define SM_PLUGIN_ABI_VERSION 2u

/* Name of the entry symbol. */
#define SM_PLUGIN_ENTRY_SYMBOL "shrink_morph_plugin_descriptor"

/* Plugin kinds. */
#define SM_PLUGIN_KIND_TRAJECTORY 1u /* direction field -> curves */
#define SM_PLUGIN_KIND_ORDERING 2u   /* curves -> print order and directions */

/* Return values of generate / order. */
#define SM_STATUS_OK 0
#define SM_STATUS_ERROR 1

/* One layer of the plate given to a trajectory plugin. */
typedef struct SmTrajectoryInput {
    size_t vertex_count;
    const double *vertices_xy;     /* 2 * vertex_count: x0, y0, x1, y1, ... (mm) */
    size_t face_count;
    const uint32_t *faces;         /* 3 * face_count, 0-based, counter-clockwise */
    const double *field_angle_rad; /* vertex_count: path direction for this layer */
    double spacing_mm;             /* distance between neighbouring curves */
    uint32_t layer_index;          /* 1 = bottom layer */
    uint32_t layer_count;
    double layer_height_mm;        /* thickness of one layer */
    double layer_z_mm;             /* height of the top of this layer */
    const char *options;           /* key=value items */
    uint64_t seed;
} SmTrajectoryInput;

/* Curves returned by a trajectory plugin: curve i is points offsets[i] .. offsets[i+1]-1. */
typedef struct SmCurvesOutput {
    size_t curve_count;
    size_t *offsets;   /* curve_count + 1 entries, offsets[0] = 0, last = point_count */
    size_t point_count;
    double *points_xy; /* 2 * point_count */
} SmCurvesOutput;

/* The curves of one layer given to an ordering plugin (same layout as SmCurvesOutput). */
typedef struct SmOrderingInput {
    size_t curve_count;
    const size_t *offsets; /* curve_count + 1 entries */
    size_t point_count;
    const double *points_xy;
    double start_xy[2];    /* nozzle position before the first curve */
    const char *options;
    uint64_t seed;
} SmOrderingInput;

/* Result of an ordering plugin. */
typedef struct SmOrderingOutput {
    size_t count;      /* must equal curve_count */
    size_t *order;     /* order[k] = input curve printed k-th; a permutation of 0..count-1 */
    uint8_t *reversed; /* per INPUT curve: 1 = printed from its last point to its first */
} SmOrderingOutput;

/* Fill *output and return SM_STATUS_OK, or return SM_STATUS_ERROR and optionally set
 * *error to a NUL-terminated message allocated by the plugin (freed by free_error). */
typedef int (*SmGenerateFn)(const SmTrajectoryInput *input, SmCurvesOutput *output,
                            char **error);
/* Version 2, optional: every layer of one plate in one call. inputs[0..count] share the
 * plate (vertices, faces), the spacing and the options, bottom layer first. On SM_STATUS_OK
 * outputs[i] holds the curves of inputs[i] (each released by free_curves); on SM_STATUS_ERROR
 * none is filled. A layer's curves may depend on the other layers of the call (one layer's
 * solve may start from another's), but the outputs must be a deterministic function of all
 * the inputs, whatever the number of threads. */
typedef int (*SmGenerateLayersFn)(const SmTrajectoryInput *inputs, size_t count,
                                  SmCurvesOutput *outputs, char **error);
typedef void (*SmFreeCurvesFn)(SmCurvesOutput *output);
typedef int (*SmOrderFn)(const SmOrderingInput *input, SmOrderingOutput *output,
                         char **error);
typedef void (*SmFreeOrderingFn)(SmOrderingOutput *output);
typedef void (*SmFreeErrorFn)(char *message);

/* What the entry symbol returns. abi_version is the first field in every ABI version.
 * A trajectory plugin sets generate and free_curves (and may set generate_layers), an
 * ordering plugin order and free_ordering (the others NULL); free_error is always set.
 * When generate_layers is NULL the host calls generate once per layer. */
typedef struct SmPluginDescriptor {
    uint32_t abi_version;       /* SM_PLUGIN_ABI_VERSION */
    uint32_t kind;              /* SM_PLUGIN_KIND_* */
    const char *name;           /* ASCII letters, digits, '-', '_', '.' */
    const char *plugin_version; /* e.g. "1.0.0" */
    const char *description;    /* one line, may be NULL */
    SmGenerateFn generate;
    SmFreeCurvesFn free_curves;
    SmOrderFn order;
    SmFreeOrderingFn free_ordering;
    SmFreeErrorFn free_error;
    SmGenerateLayersFn generate_layers; /* version 2; may be NULL */
} SmPluginDescriptor;

/* The entry point every plugin library exports. */
const SmPluginDescriptor *shrink_morph_plugin_descriptor(void);

#ifdef __cplusplus
}
#endif

#endif /* SHRINK_MORPH_PLUGIN_H */
