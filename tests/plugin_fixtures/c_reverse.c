/*
 * A tiny ordering plugin written in C against shrink_morph_plugin.h, compiled and loaded by
 * tests/plugins.rs: prints the curves in reverse input order, each reversed. Options:
 * `fault=short` returns one entry too few, `fault=flag` a reversal flag of 2, both of which
 * the host must refuse (the Rust glue cannot produce them, so only C tests these checks).
 */
#include <stdlib.h>
#include <string.h>

#include "shrink_morph_plugin.h"

static int order(const SmOrderingInput *input, SmOrderingOutput *output, char **error) {
    size_t n = input->curve_count;
    (void)error;
    output->order = malloc((n + 1) * sizeof(size_t));
    output->reversed = malloc(n + 1);
    if (!output->order || !output->reversed) {
        free(output->order);
        free(output->reversed);
        return SM_STATUS_ERROR; /* no message: the host must cope */
    }
    for (size_t k = 0; k < n; k++) {
        output->order[k] = n - 1 - k;
        output->reversed[k] = 1;
    }
    output->count = n;
    if (strstr(input->options, "fault=short") && n > 0) output->count = n - 1;
    if (strstr(input->options, "fault=flag") && n > 0) output->reversed[0] = 2;
    return SM_STATUS_OK;
}

static void free_ordering(SmOrderingOutput *output) {
    free(output->order);
    free(output->reversed);
    output->order = NULL;
    output->reversed = NULL;
}

static void free_error(char *message) { free(message); }

static const SmPluginDescriptor descriptor = {
    SM_PLUGIN_ABI_VERSION,
    SM_PLUGIN_KIND_ORDERING,
    "c-reverse",
    "0.2.0",
    "reverse order, every curve reversed (C test plugin)",
    NULL,
    NULL,
    order,
    free_ordering,
    free_error,
    NULL, /* generate_layers */
};

const SmPluginDescriptor *shrink_morph_plugin_descriptor(void) { return &descriptor; }
