/* Streams an Aria MPS recording through hmd2's C API as an XR runtime would: one thread pushes
 * the head poses (closed_loop_trajectory.csv, ~1 kHz) at the recording's own pace and the SLAM
 * points a tenth at a time (one batch per second), another thread asks for the body at 90 Hz at a
 * display time 11 ms past the newest head pose, in the XR_META_body_tracking_full_body layout.
 * At the end it prints a few joints and, when given an output file, writes every finalised
 * frame (native joint set, stage space) for the equality test.
 *
 *   cc -O2 -std=c11 -pthread -Iinclude examples/c/stream.c -Ltarget/release -lhmd2_ffi -o stream
 *   ORT_DYLIB_PATH=... ./stream MODEL_DIR SEQUENCE_DIR [SECONDS] [FRAMES_OUT] [--fast]
 *
 * SEQUENCE_DIR holds closed_loop_trajectory.csv and global_points.csv.gz or
 * semidense_points.csv.gz (read through `gzip -dc`); --fast pushes without waiting for the
 * recording's clock (CI under a leak checker). Exit status 0 on success. */
#define _POSIX_C_SOURCE 200809L
#include <errno.h>
#include <pthread.h>
#include <stdatomic.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "hmd2.h"

typedef struct {
    int64_t t_ns;
    Hmd2Posef pose;
    float quality;
} Sample;

typedef struct {
    Sample *samples;
    size_t n_samples;
    float *xyz, *inv_dist_std, *dist_std;
    size_t n_points;
    Hmd2Tracker *tracker;
    int fast;
    atomic_llong newest_ns;
    atomic_int done;
    /* render thread results */
    long calls, active, errors;
    int64_t max_body_extrapolation_ns, max_head_extrapolation_ns;
    Hmd2JointLocation last[84];
} Stream;

static int column(char *header, const char *name) {
    int i = 0;
    for (char *tok = strtok(header, ",\n\r"); tok; tok = strtok(NULL, ",\n\r"), i++)
        if (strcmp(tok, name) == 0) return i;
    return -1;
}

/* Splits a CSV line in place; returns the number of fields (at most max). */
static int fields(char *line, char **out, int max) {
    int n = 0;
    char *p = line;
    while (n < max) {
        out[n++] = p;
        char *c = strchr(p, ',');
        if (!c) break;
        *c = 0;
        p = c + 1;
    }
    return n;
}

/* The MPS SLAM folder: DIR itself, DIR/trajectory, DIR/slam or DIR/recording_head/mps/slam. */
static const char *slam_dir(const char *dir) {
    static char found[4096];
    const char *subs[] = {"", "/trajectory", "/slam", "/recording_head/mps/slam"};
    for (int k = 0; k < 4; k++) {
        char path[4200];
        snprintf(found, sizeof found, "%s%s", dir, subs[k]);
        snprintf(path, sizeof path, "%s/closed_loop_trajectory.csv", found);
        FILE *f = fopen(path, "r");
        if (f) { fclose(f); return found; }
    }
    return dir;
}

static int read_trajectory(const char *dir, Stream *s) {
    char path[4200], line[4096], header[4096];
    snprintf(path, sizeof path, "%s/closed_loop_trajectory.csv", dir);
    FILE *f = fopen(path, "r");
    if (!f) { fprintf(stderr, "cannot open %s: %s\n", path, strerror(errno)); return -1; }
    if (!fgets(line, sizeof line, f)) { fclose(f); return -1; }
    const char *names[] = {"tracking_timestamp_us", "tx_world_device", "ty_world_device", "tz_world_device",
                           "qx_world_device", "qy_world_device", "qz_world_device", "qw_world_device",
                           "quality_score"};
    int col[9];
    for (int k = 0; k < 9; k++) {
        strcpy(header, line);
        col[k] = column(header, names[k]);
        if (col[k] < 0) { fprintf(stderr, "%s: no column %s\n", path, names[k]); fclose(f); return -1; }
    }
    size_t cap = 16384;
    s->samples = malloc(cap * sizeof(Sample));
    s->n_samples = 0;
    char *fv[64];
    while (fgets(line, sizeof line, f)) {
        int n = fields(line, fv, 64);
        if (n < 20) continue;
        if (s->n_samples == cap) { cap *= 2; s->samples = realloc(s->samples, cap * sizeof(Sample)); }
        Sample *x = &s->samples[s->n_samples++];
        x->t_ns = strtoll(fv[col[0]], NULL, 10) * 1000;
        x->pose.position = (Hmd2Vector3f){(float)strtod(fv[col[1]], NULL), (float)strtod(fv[col[2]], NULL),
                                          (float)strtod(fv[col[3]], NULL)};
        x->pose.orientation = (Hmd2Quatf){(float)strtod(fv[col[4]], NULL), (float)strtod(fv[col[5]], NULL),
                                          (float)strtod(fv[col[6]], NULL), (float)strtod(fv[col[7]], NULL)};
        x->quality = (float)strtod(fv[col[8]], NULL);
    }
    fclose(f);
    return s->n_samples > 0 ? 0 : -1;
}

static int read_points(const char *dir, Stream *s) {
    const char *names[] = {"global_points.csv.gz", "semidense_points.csv.gz"};
    char path[4200], cmd[8400], line[4096], header[4096];
    FILE *p = NULL;
    for (int k = 0; k < 2 && !p; k++) {
        snprintf(path, sizeof path, "%s/%s", dir, names[k]);
        FILE *probe = fopen(path, "rb");
        if (!probe) continue;
        fclose(probe);
        snprintf(cmd, sizeof cmd, "gzip -dc '%s'", path);
        p = popen(cmd, "r");
    }
    s->n_points = 0;
    if (!p) return 0; /* no points: the tracker runs without the scene */
    if (!fgets(line, sizeof line, p)) { pclose(p); return -1; }
    const char *cols[] = {"px_world", "py_world", "pz_world", "inv_dist_std", "dist_std"};
    int col[5];
    for (int k = 0; k < 5; k++) {
        strcpy(header, line);
        col[k] = column(header, cols[k]);
        if (col[k] < 0) { fprintf(stderr, "%s: no column %s\n", path, cols[k]); pclose(p); return -1; }
    }
    size_t cap = 65536;
    s->xyz = malloc(cap * 3 * sizeof(float));
    s->inv_dist_std = malloc(cap * sizeof(float));
    s->dist_std = malloc(cap * sizeof(float));
    char *fv[16];
    while (fgets(line, sizeof line, p)) {
        int n = fields(line, fv, 16);
        if (n < 7) continue;
        if (s->n_points == cap) {
            cap *= 2;
            s->xyz = realloc(s->xyz, cap * 3 * sizeof(float));
            s->inv_dist_std = realloc(s->inv_dist_std, cap * sizeof(float));
            s->dist_std = realloc(s->dist_std, cap * sizeof(float));
        }
        size_t i = s->n_points++;
        for (int k = 0; k < 3; k++) s->xyz[3 * i + k] = (float)strtod(fv[col[k]], NULL);
        s->inv_dist_std[i] = (float)strtod(fv[col[3]], NULL);
        s->dist_std[i] = (float)strtod(fv[col[4]], NULL);
    }
    pclose(p);
    return 0;
}

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static void sleep_s(double s) {
    if (s <= 0) return;
    struct timespec ts = {(time_t)s, (long)((s - (time_t)s) * 1e9)};
    nanosleep(&ts, NULL);
}

static int check(Hmd2Status st, const char *what) {
    if (st != HMD2_STATUS_OK) {
        fprintf(stderr, "%s failed (%d): %s\n", what, (int)st, hmd2_last_error_message());
        return -1;
    }
    return 0;
}

static void *render(void *arg) {
    Stream *s = arg;
    Hmd2LocateInfo info;
    while (!atomic_load(&s->done)) {
        int64_t newest = atomic_load(&s->newest_ns);
        if (newest > 0) {
            Hmd2Status st = hmd2_locate(s->tracker, newest + 11000000, HMD2_JOINT_SET_XR_META_FULL_BODY, s->last,
                                        84, &info);
            s->calls++;
            if (st != HMD2_STATUS_OK) {
                s->errors++;
            } else if (info.is_active) {
                s->active++;
                if (info.body_extrapolation_ns > s->max_body_extrapolation_ns)
                    s->max_body_extrapolation_ns = info.body_extrapolation_ns;
                if (info.head_extrapolation_ns > s->max_head_extrapolation_ns)
                    s->max_head_extrapolation_ns = info.head_extrapolation_ns;
            }
        }
        sleep_s(1.0 / 90.0);
    }
    return NULL;
}

int main(int argc, char **argv) {
    int fast = 0, nargs = 0;
    const char *args[4] = {0};
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--fast") == 0) fast = 1;
        else if (nargs < 4) args[nargs++] = argv[i];
    }
    if (nargs < 2) {
        fprintf(stderr, "usage: %s MODEL_DIR SEQUENCE_DIR [SECONDS] [FRAMES_OUT] [--fast]\n", argv[0]);
        return 2;
    }
    double seconds = nargs > 2 ? atof(args[2]) : 1e9;
    const char *frames_out = nargs > 3 ? args[3] : NULL;
    if (hmd2_abi_version() != HMD2_ABI_VERSION) {
        fprintf(stderr, "library ABI %u, header ABI %u\n", hmd2_abi_version(), HMD2_ABI_VERSION);
        return 1;
    }

    static Stream s;
    s.fast = fast;
    const char *dir = slam_dir(args[1]);
    if (read_trajectory(dir, &s) != 0 || read_points(dir, &s) != 0) return 1;

    Hmd2Config config;
    if (check(hmd2_config_default(&config), "hmd2_config_default")) return 1;
    config.latency_frames = 10;
    if (check(hmd2_tracker_create(args[0], &config, &s.tracker), "hmd2_tracker_create")) return 1;

    pthread_t renderer;
    pthread_create(&renderer, NULL, render, &s);

    int rc = 0;
    size_t chunk = (s.n_points + 9) / 10, next_chunk = 0, pushed = 0, retries = 0;
    double next_points_s = 0.0, start = now_s();
    int64_t t0 = s.samples[0].t_ns;
    for (size_t i = 0; i < s.n_samples; i++) {
        Sample *x = &s.samples[i];
        double t = (x->t_ns - t0) * 1e-9;
        if (t > seconds) break;
        if (!fast) sleep_s(t - (now_s() - start));
        if (t >= next_points_s && next_chunk < s.n_points) {
            size_t n = s.n_points - next_chunk < chunk ? s.n_points - next_chunk : chunk;
            Hmd2Status st;
            while ((st = hmd2_push_points(s.tracker, n, s.xyz + 3 * next_chunk, s.inv_dist_std + next_chunk,
                                          s.dist_std + next_chunk)) == HMD2_STATUS_QUEUE_FULL)
                sleep_s(0.001), retries++;
            if (check(st, "hmd2_push_points")) { rc = 1; break; }
            next_chunk += n;
            next_points_s += 1.0;
        }
        Hmd2Status st;
        while ((st = hmd2_push_head_pose(s.tracker, x->t_ns, &x->pose, x->quality)) == HMD2_STATUS_QUEUE_FULL)
            sleep_s(0.001), retries++; /* inference is behind: back off, keep the sample */
        if (check(st, "hmd2_push_head_pose")) { rc = 1; break; }
        atomic_store(&s.newest_ns, x->t_ns);
        pushed++;
    }
    if (!rc && check(hmd2_flush(s.tracker), "hmd2_flush")) rc = 1;
    atomic_store(&s.done, 1);
    pthread_join(renderer, NULL);

    /* The skeleton, and the last body the render thread saw. */
    Hmd2SkeletonJoint skeleton[84];
    uint32_t generation = 0;
    if (!rc && check(hmd2_get_skeleton(s.tracker, HMD2_JOINT_SET_XR_META_FULL_BODY, skeleton, 84, &generation),
                     "hmd2_get_skeleton"))
        rc = 1;
    printf("%zu head samples pushed (%zu waits for a full queue), %zu scene points; %ld locate calls at 90 Hz, "
           "%ld with a body, %ld errors; body up to %.0f ms past the newest finalised frame, head extrapolated up "
           "to %.1f ms; body height %.2f m, skeleton generation %u\n",
           pushed, retries, next_chunk, s.calls, s.active, s.errors, s.max_body_extrapolation_ns / 1e6,
           s.max_head_extrapolation_ns / 1e6, hmd2_get_body_height(s.tracker), generation);
    const int show[] = {7, 1, 11, 19, 73, 20}; /* XrFullBodyJointMETA indices */
    const char *names[] = {"HEAD", "HIPS", "LEFT_ARM_LOWER", "LEFT_HAND_WRIST", "LEFT_FOOT_ANKLE",
                           "LEFT_HAND_THUMB_METACARPAL"};
    for (int k = 0; k < 6; k++) {
        Hmd2JointLocation *j = &s.last[show[k]];
        printf("  %-22s flags 0x%llx  position (%.3f, %.3f, %.3f) m  parent %d\n", names[k],
               (unsigned long long)j->location_flags, j->pose.position.x, j->pose.position.y, j->pose.position.z,
               skeleton[show[k]].parent_joint);
    }

    /* Every finalised frame, native joints, for the equality test. */
    if (!rc) {
        FILE *out = frames_out ? fopen(frames_out, "w") : NULL;
        if (frames_out && !out) { fprintf(stderr, "cannot write %s\n", frames_out); rc = 1; }
        uint32_t nj = hmd2_joint_count(s.tracker, HMD2_JOINT_SET_NATIVE);
        Hmd2JointLocation *joints = calloc(nj ? nj : 1, sizeof *joints);
        int64_t t;
        long frames = 0;
        Hmd2Status st;
        while ((st = hmd2_next_frame(s.tracker, HMD2_JOINT_SET_NATIVE, joints, nj, &t)) == HMD2_STATUS_OK) {
            frames++;
            if (out) {
                fprintf(out, "%lld", (long long)t);
                for (uint32_t k = 0; k < nj; k++)
                    fprintf(out, " %.9g %.9g %.9g %.9g %.9g %.9g %.9g", joints[k].pose.orientation.x,
                            joints[k].pose.orientation.y, joints[k].pose.orientation.z, joints[k].pose.orientation.w,
                            joints[k].pose.position.x, joints[k].pose.position.y, joints[k].pose.position.z);
                fprintf(out, "\n");
            }
        }
        if (st != HMD2_STATUS_NO_FRAME) rc = check(st, "hmd2_next_frame") ? 1 : rc;
        printf("%ld finalised frames\n", frames);
        if (frames == 0) rc = 1;
        free(joints);
        if (out) fclose(out);
    }

    /* Refusals: a null handle, an unknown joint set, a short array. */
    Hmd2JointLocation one[1];
    if (hmd2_locate(NULL, 0, 0, one, 1, NULL) != HMD2_STATUS_NULL_ARGUMENT ||
        hmd2_locate(s.tracker, 0, 99, one, 1, NULL) != HMD2_STATUS_INVALID_ARGUMENT ||
        hmd2_locate(s.tracker, 0, HMD2_JOINT_SET_XR_FB_BODY, one, 1, NULL) != HMD2_STATUS_BUFFER_TOO_SMALL) {
        fprintf(stderr, "a bad argument was not refused\n");
        rc = 1;
    }
    if (s.errors) rc = 1;

    hmd2_tracker_destroy(s.tracker);
    free(s.samples);
    free(s.xyz);
    free(s.inv_dist_std);
    free(s.dist_std);
    return rc;
}
