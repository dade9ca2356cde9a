/*
 * A tiny trajectory plugin written in C against shrink_morph_plugin.h, compiled and loaded
 * by tests/plugins.rs. It draws horizontal lines `spacing_mm` apart across the bounding box
 * of the plate (no clipping). Compile-time variants make broken plugins for the tests:
 *   -DSM_TEST_NAME='"x"'      another plugin name
 *   -DSM_TEST_WRONG_ABI       a descriptor of ABI version 99
 *   -DSM_TEST_ABI_V1          a descriptor of ABI version 1 (no generate_layers)
 *   -DSM_TEST_UNKNOWN_KIND    a descriptor of kind 7
 *   -DSM_TEST_NO_ENTRY        no entry symbol at all
 * Options: `fault=nan` puts a NaN in the first curve, `fault=outside` moves it 1 m away,
 * `fault=error` fails with a message.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "shrink_morph_plugin.h"

#ifndef SM_TEST_NAME
#define SM_TEST_NAME "c-lines"
#endif

static char *copy_message(const char *text) {
    char *message = malloc(strlen(text) + 1);
    if (message) strcpy(message, text);
    return message;
}

static int generate(const SmTrajectoryInput *input, SmCurvesOutput *output, char **error) {
    if (input->vertex_count == 0 || !(input->spacing_mm > 0.0)) {
        *error = copy_message("empty plate or bad spacing");
        return SM_STATUS_ERROR;
    }
    if (strstr(input->options, "fault=error")) {
        *error = copy_message("c-lines was asked to fail");
        return SM_STATUS_ERROR;
    }
    double lo[2] = {INFINITY, INFINITY}, hi[2] = {-INFINITY, -INFINITY};
    for (size_t i = 0; i < input->vertex_count; i++) {
        for (int k = 0; k < 2; k++) {
            double c = input->vertices_xy[2 * i + k];
            if (c < lo[k]) lo[k] = c;
            if (c > hi[k]) hi[k] = c;
        }
    }
    size_t count = (size_t)floor((hi[1] - lo[1]) / input->spacing_mm) + 1;
    output->curve_count = count;
    output->point_count = 2 * count;
    output->offsets = malloc((count + 1) * sizeof(size_t));
    output->points_xy = malloc(4 * count * sizeof(double));
    if (!output->offsets || !output->points_xy) {
        free(output->offsets);
        free(output->points_xy);
        *error = copy_message("out of memory");
        return SM_STATUS_ERROR;
    }
    for (size_t i = 0; i <= count; i++) output->offsets[i] = 2 * i;
    for (size_t i = 0; i < count; i++) {
        double y = lo[1] + (double)i * input->spacing_mm;
        double *p = output->points_xy + 4 * i;
        p[0] = lo[0];
        p[1] = y;
        p[2] = hi[0];
        p[3] = y;
    }
    if (strstr(input->options, "fault=nan")) output->points_xy[1] = NAN;
    if (strstr(input->options, "fault=outside")) output->points_xy[0] = lo[0] - 1000.0;
    return SM_STATUS_OK;
}

static void free_curves(SmCurvesOutput *output) {
    free(output->offsets);
    free(output->points_xy);
    output->offsets = NULL;
    output->points_xy = NULL;
}

static void free_error(char *message) { free(message); }

static const SmPluginDescriptor descriptor = {
#ifdef SM_TEST_WRONG_ABI
    99u,
#elif defined(SM_TEST_ABI_V1)
    1u,
#else
    SM_PLUGIN_ABI_VERSION,
#endif
#ifdef SM_TEST_UNKNOWN_KIND
    7u,
#else
    SM_PLUGIN_KIND_TRAJECTORY,
#endif
    SM_TEST_NAME,
    "1.0.0",
    "horizontal lines across the bounding box (C test plugin)",
    generate,
    free_curves,
    NULL,
    NULL,
    free_error,
    NULL, /* generate_layers: layer by layer */
};

#ifndef SM_TEST_NO_ENTRY
const SmPluginDescriptor *shrink_morph_plugin_descriptor(void) { return &descriptor; }
#else
const SmPluginDescriptor *some_other_symbol(void) { return &descriptor; }
#endif
