// Register-only FMA throughput of one core: 12 independent accumulators (enough to cover the
// FMA latency on two pipes), 8-lane (AVX2) or, built with -mavx512f, 16-lane (AVX-512); prints
// GFLOP/s per repeat. The machine's arithmetic ceiling for the README's "why 32 samples cannot
// cost 8x one sample". Run one copy, then two at once for both cores:
//   gcc -O3 -mavx2 -mfma benches/fma_peak.c -o /tmp/fma_peak && /tmp/fma_peak
//   gcc -O3 -mavx512f -mfma benches/fma_peak.c -o /tmp/fma_peak   (where the CPU has AVX-512)
//   (/tmp/fma_peak > /tmp/a.log & /tmp/fma_peak > /tmp/b.log; wait; paste /tmp/a.log /tmp/b.log)
#include <immintrin.h>
#include <stdio.h>
#include <time.h>
#ifdef __AVX512F__
typedef __m512 vec;
#define LANES 16
#define SET1 _mm512_set1_ps
#define FMADD _mm512_fmadd_ps
#define STORE _mm512_storeu_ps
#else
typedef __m256 vec;
#define LANES 8
#define SET1 _mm256_set1_ps
#define FMADD _mm256_fmadd_ps
#define STORE _mm256_storeu_ps
#endif
int main(void) {
    vec a[12];
    for (int i = 0; i < 12; i++) a[i] = SET1(1.0f + i * 1e-3f);
    vec x = SET1(0.999999f), y = SET1(1e-7f);
    const long N = 400000000L / 12;
    printf("# %d lanes\n", LANES);
    for (int rep = 0; rep < 12; rep++) {
        struct timespec t0, t1;
        clock_gettime(CLOCK_MONOTONIC, &t0);
        for (long n = 0; n < N; n++) {
            for (int i = 0; i < 12; i++) a[i] = FMADD(a[i], x, y);
        }
        clock_gettime(CLOCK_MONOTONIC, &t1);
        double s = (t1.tv_sec - t0.tv_sec) + 1e-9 * (t1.tv_nsec - t0.tv_nsec);
        float sink = 0; float buf[LANES];
        for (int i = 0; i < 12; i++) { STORE(buf, a[i]); sink += buf[0]; }
        printf("%.1f GFLOP/s (sink %g)\n", N * 12.0 * LANES * 2 / s / 1e9, sink);
    }
    return 0;
}
