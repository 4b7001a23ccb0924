/* FFTW's own complex 2-D FFT, single precision, FFTW_MEASURE, one thread or
 * more: the yardstick of docs/SPEED.md. Build and run with
 * docs/bench/compare_fftw.sh (needs Debian's libfftw3-dev). Prints one JSON
 * object per size: median and min seconds of fftwf_execute over R runs. */
#include <fftw3.h>
#include <stdio.h>
#include <stdlib.h>
#include <time.h>

static double now(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + 1e-9 * t.tv_nsec;
}

static int cmp(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

int main(int argc, char **argv) {
    int n = argc > 1 ? atoi(argv[1]) : 1024;
    int threads = argc > 2 ? atoi(argv[2]) : 1;
    int repeat = argc > 3 ? atoi(argv[3]) : 30;
    if (threads > 1) {
        fftwf_init_threads();
        fftwf_plan_with_nthreads(threads);
    }
    fftwf_complex *buf = fftwf_malloc(sizeof(fftwf_complex) * n * n);
    fftwf_plan p = fftwf_plan_dft_2d(n, n, buf, buf, FFTW_FORWARD, FFTW_MEASURE);
    for (long i = 0; i < (long)n * n; i++) {
        buf[i][0] = (float)((i * 7919) % 1000) / 1000.0f;
        buf[i][1] = 0.0f;
    }
    double *t = malloc(sizeof(double) * repeat);
    fftwf_execute(p);
    for (int r = 0; r < repeat; r++) {
        double t0 = now();
        fftwf_execute(p);
        t[r] = now() - t0;
    }
    qsort(t, repeat, sizeof(double), cmp);
    double median = repeat % 2 ? t[repeat / 2] : 0.5 * (t[repeat / 2 - 1] + t[repeat / 2]);
    printf("{\"n\":%d,\"library\":\"fftw3f c2c 2-D, FFTW_MEASURE\",\"threads\":%d,\"median_seconds\":%.6g,\"min_seconds\":%.6g}\n", n, threads, median, t[0]);
    fftwf_destroy_plan(p);
    fftwf_free(buf);
    return 0;
}
