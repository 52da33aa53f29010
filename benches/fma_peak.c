// Register-only FMA throughput of one core: 12 independent 8-lane f32 accumulators (enough to
// cover the FMA latency on two pipes); prints GFLOP/s per repeat. The machine's arithmetic
// ceiling for the README's "why 32 samples cannot cost 8x one sample". Run one copy, then two
// at once for both cores:
//   gcc -O3 -mavx2 -mfma benches/fma_peak.c -o /tmp/fma_peak && /tmp/fma_peak
//   (/tmp/fma_peak > /tmp/a.log & /tmp/fma_peak > /tmp/b.log; wait; paste /tmp/a.log /tmp/b.log)
#include <immintrin.h>
#include <stdio.h>
#include <time.h>
int main(void) {
    __m256 a[12];
    for (int i = 0; i < 12; i++) a[i] = _mm256_set1_ps(1.0f + i * 1e-3f);
    __m256 x = _mm256_set1_ps(0.999999f), y = _mm256_set1_ps(1e-7f);
    const long N = 400000000L / 12;
    for (int rep = 0; rep < 12; rep++) {
        struct timespec t0, t1;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        for (long n = 0; n < N; n++) {
            for (int i = 0; i < 12; i++) a[i] = _mm256_fmadd_ps(a[i], x, y);
        }
        clock_gettime(CLOCK_MONOTONIC, &t1);
        double s = (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec);
        float sink = 0; float buf[8];
        for (int i = 0; i < 12; i++) { _mm256_storeu_ps(buf, a[i]); sink += buf[0]; }
        printf("%.1f GFLOP/s (sink %g)\n", N * 12.0 * 16 / s / 1e9, sink);
    }
    return 0;
}
