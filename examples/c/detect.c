/*
 * utm from C: load a detector, detect people in a picture, print them, and with --mc print the
 * size and the largest value of each uncertainty map. The picture is a pseudo-RGB frame (R radar
 * depth, G = B thermal), or with --thermal a thermal camera's picture alone (8- or 16-bit grey,
 * or false colour read back through --palette), run with an empty radar channel.
 *
 *   cargo build --release
 *   cc examples/c/detect.c -Iinclude -Ltarget/release -lutm -Wl,-rpath,"$PWD/target/release" -o utm-detect
 *   ./utm-detect weights/example/images/example.png
 *   ./utm-detect weights/example/thermal/example.png --thermal
 *
 * Usage: utm-detect IMAGE [--thermal] [--palette P] [--weights W] [--device cpu|gpu|auto] [--conf C]
 *                   [--iou I] [--mc T]
 * Prints one line per detection: class_id name score x1 y1 x2 y2 (the input image's pixels).
 */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "utm.h"

/* The status codes are enum constants: they compose in expressions as the integers they are. */
_Static_assert(1 - UTM_ERR_INPUT == 3 && UTM_OK == 0, "status codes are plain int constants");

static int fail(const char *what) {
    const char *msg = utm_last_error();
    fprintf(stderr, "utm-detect: %s: %s\n", what, msg ? msg : "(no message)");
    return 1;
}

#define USAGE "usage: %s IMAGE [--thermal] [--palette P] [--weights W] [--device cpu|gpu|auto] [--conf C] [--iou I] [--mc T]\n"

/* What to detect in and how: a pseudo-RGB frame, or with `palette` set a thermal picture alone. */
typedef struct {
    const char *image, *palette;
    float conf, iou;
} Request;

/* Detect into a buffer that grows when the library says it was too small. */
static int detect(UtmDetector *det, const Request *req, UtmDetection **dets, size_t *count) {
    size_t capacity = 4;
    for (;;) {
        UtmDetection *buf = realloc(*dets, capacity * sizeof **dets);
        if (buf == NULL) return UTM_ERR_ARGUMENT;
        *dets = buf;
        int rc = req->palette != NULL
                     ? utm_detect_thermal(det, req->image, req->palette, req->conf, req->iou, *dets, capacity, count)
                     : utm_detect_image(det, req->image, req->conf, req->iou, *dets, capacity, count);
        if (rc != UTM_ERR_CAPACITY) return rc;
        capacity = *count; /* count holds how many there are */
    }
}

/* The shape and largest value of one map of the last detection. */
static int print_map(UtmDetector *det, uint32_t which, const char *name) {
    uint32_t c, h, w;
    if (utm_map_shape(det, which, &c, &h, &w) != UTM_OK) return fail("map shape");
    size_t n = (size_t)c * h * w;
    float *map = malloc(n * sizeof *map);
    if (map == NULL) return 1;
    if (utm_map_copy(det, which, map, n) != UTM_OK) {
        free(map);
        return fail("map copy");
    }
    float top = 0.0f;
    for (size_t i = 0; i < n; i++) top = map[i] > top ? map[i] : top;
    printf("map %s %ux%ux%u max %.6g\n", name, c, h, w, top);
    free(map);
    return 0;
}

int main(int argc, char **argv) {
    const char *weights = NULL, *device = "auto", *palette = "auto";
    Request req = {NULL, NULL, 0.25f, 0.45f};
    int thermal = 0;
    unsigned samples = 0;
    for (int i = 1; i < argc; i++) {
        int more = i + 1 < argc;
        if (strcmp(argv[i], "--thermal") == 0) thermal = 1;
        else if (more && strcmp(argv[i], "--palette") == 0) palette = argv[++i];
        else if (more && strcmp(argv[i], "--weights") == 0) weights = argv[++i];
        else if (more && strcmp(argv[i], "--device") == 0) device = argv[++i];
        else if (more && strcmp(argv[i], "--conf") == 0) req.conf = strtof(argv[++i], NULL);
        else if (more && strcmp(argv[i], "--iou") == 0) req.iou = strtof(argv[++i], NULL);
        else if (more && strcmp(argv[i], "--mc") == 0) samples = (unsigned)strtoul(argv[++i], NULL, 10);
        else if (req.image == NULL && argv[i][0] != '-') req.image = argv[i];
        else {
            fprintf(stderr, USAGE, argv[0]);
            return 2;
        }
    }
    if (req.image == NULL) {
        fprintf(stderr, USAGE, argv[0]);
        return 2;
    }
    if (thermal) req.palette = palette;

    UtmDetector *det = utm_detector_new(weights, device); /* weights NULL: the shipped checkpoint */
    if (det == NULL) return fail("loading the detector");
    if (samples > 0 && utm_detector_set_mc(det, samples, 0) != UTM_OK) {
        utm_detector_free(det);
        return fail("MC dropout");
    }

    UtmDetection *dets = NULL;
    size_t count = 0;
    int status = 0;
    if (detect(det, &req, &dets, &count) != UTM_OK) {
        status = fail(req.image);
    } else {
        const char *warning = utm_detector_warning(det); /* NULL: nothing to warn of */
        if (warning != NULL) fprintf(stderr, "utm-detect: warning: %s\n", warning);
        for (size_t i = 0; i < count; i++) {
            const UtmDetection *d = &dets[i];
            printf("%d %s %.6f %.4f %.4f %.4f %.4f\n", d->class_id, utm_detector_class_name(det, d->class_id), d->score,
                   d->x1, d->y1, d->x2, d->y2);
        }
        if (samples > 0) {
            status = print_map(det, UTM_MAP_THERMAL_VARIANCE, "thermal_variance");
            if (status == 0) status = print_map(det, UTM_MAP_RADAR_VARIANCE, "radar_variance");
        }
    }
    free(dets);
    utm_detector_free(det);
    return status;
}
