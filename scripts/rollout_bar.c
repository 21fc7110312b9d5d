/* The per-core bar for jaxsat's rollout kernel: uniform random rollouts from the root, single
 * threaded, in plain C (docs/BENCHMARKS.md, scripts/bench_c_bar.py compiles and runs it).
 *
 * Same semantics as jaxsat's "uniform" policy (the paper's): at each step every window of the
 * current orbit that fits (not used, starts by its latest start after the setup from the last
 * observation, memory and energy within capacity) and "end orbit" are the legal actions, and one
 * is drawn uniformly. float32 arithmetic like the JAX kernel.
 *
 * Input (text, written by scripts/bench_c_bar.py): "M N", N profits, then per orbit
 * "W memory_capacity memory_rate energy_capacity energy_rate", W lines "task start latest duration p",
 * W rows of setup times, W rows of slew energies (orbit-local times).
 * Usage: rollout_bar INSTANCE.txt SECONDS   -> prints "rollouts N seconds S rate R mean_value V"
 */
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

typedef struct {
    int w;
    float mem_cap, mem_rate, en_cap, en_rate;
    int *task;
    float *start, *latest, *duration, *p, *setup, *slew;
} Orbit;

static uint64_t rng_state = 0x9E3779B97F4A7C15ull;

static inline uint64_t next_random(void) { /* xorshift64* */
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    return rng_state * 0x2545F4914F6CDD1Dull;
}

static void need(int ok, const char *what) {
    if (!ok) {
        fprintf(stderr, "rollout_bar: bad input (%s)\n", what);
        exit(2);
    }
}

static double now_s(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + 1e-9 * ts.tv_nsec;
}

int main(int argc, char **argv) {
    need(argc == 3, "usage: rollout_bar INSTANCE.txt SECONDS");
    FILE *f = fopen(argv[1], "r");
    need(f != NULL, "cannot open the instance");
    double seconds = atof(argv[2]);
    int m, n;
    need(fscanf(f, "%d %d", &m, &n) == 2, "M N");
    float *profit = malloc(sizeof(float) * n);
    for (int i = 0; i < n; i++) need(fscanf(f, "%f", &profit[i]) == 1, "profit");
    Orbit *orbits = calloc(m, sizeof(Orbit));
    int wmax = 1;
    for (int k = 0; k < m; k++) {
        Orbit *o = &orbits[k];
        need(fscanf(f, "%d %f %f %f %f", &o->w, &o->mem_cap, &o->mem_rate, &o->en_cap, &o->en_rate) == 5, "orbit header");
        int w = o->w;
        if (w > wmax) wmax = w;
        o->task = malloc(sizeof(int) * (w ? w : 1));
        o->start = malloc(sizeof(float) * (w ? w : 1));
        o->latest = malloc(sizeof(float) * (w ? w : 1));
        o->duration = malloc(sizeof(float) * (w ? w : 1));
        o->p = malloc(sizeof(float) * (w ? w : 1));
        o->setup = malloc(sizeof(float) * (w ? w * w : 1));
        o->slew = malloc(sizeof(float) * (w ? w * w : 1));
        for (int j = 0; j < w; j++)
            need(fscanf(f, "%d %f %f %f %f", &o->task[j], &o->start[j], &o->latest[j], &o->duration[j], &o->p[j]) == 5, "window");
        for (int j = 0; j < w * w; j++) need(fscanf(f, "%f", &o->setup[j]) == 1, "setup");
        for (int j = 0; j < w * w; j++) need(fscanf(f, "%f", &o->slew[j]) == 1, "slew");
    }
    fclose(f);

    float *fail = malloc(sizeof(float) * n);
    unsigned char *used = malloc(wmax);
    int *legal = malloc(sizeof(int) * wmax);
    long rollouts = 0;
    double total_value = 0.0;
    double t0 = now_s(), elapsed = 0.0;
    while (elapsed < seconds) {
        for (int batch = 0; batch < 64; batch++) {
            for (int i = 0; i < n; i++) fail[i] = 1.0f;
            for (int k = 0; k < m; k++) {
                const Orbit *o = &orbits[k];
                int last = -1;
                float t = 0.0f, mem = 0.0f, en = 0.0f;
                for (int j = 0; j < o->w; j++) used[j] = 0;
                for (;;) {
                    int count = 0;
                    for (int j = 0; j < o->w; j++) {
                        if (used[j]) continue;
                        float begin = o->start[j];
                        float slew = 0.0f;
                        if (last >= 0) {
                            float ready = t + o->setup[last * o->w + j];
                            if (ready > begin) begin = ready;
                            slew = o->slew[last * o->w + j];
                        }
                        float d = o->duration[j];
                        if (begin <= o->latest[j] && mem + o->mem_rate * d <= o->mem_cap &&
                            en + o->en_rate * d + slew <= o->en_cap)
                            legal[count++] = j;
                    }
                    int pick = (int)(next_random() % (uint64_t)(count + 1));
                    if (pick == count) break; /* "end orbit" */
                    int j = legal[pick];
                    float begin = o->start[j], slew = 0.0f;
                    if (last >= 0) {
                        float ready = t + o->setup[last * o->w + j];
                        if (ready > begin) begin = ready;
                        slew = o->slew[last * o->w + j];
                    }
                    t = begin + o->duration[j];
                    mem += o->mem_rate * o->duration[j];
                    en += o->en_rate * o->duration[j] + slew;
                    used[j] = 1;
                    fail[o->task[j]] *= 1.0f - o->p[j];
                    last = j;
                }
            }
            float value = 0.0f;
            for (int i = 0; i < n; i++) value += profit[i] * (1.0f - fail[i]);
            total_value += value;
            rollouts++;
        }
        elapsed = now_s() - t0;
    }
    printf("rollouts %ld seconds %.4f rate %.1f mean_value %.6f\n", rollouts, elapsed, rollouts / elapsed, total_value / rollouts);
    return 0;
}
