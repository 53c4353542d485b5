/* The latency and throughput of the block pair kernel's arithmetic chain (a four-lane square
 * root, then a division and the operations around them) on this processor: one chain against
 * eight independent ones (docs/performance.md, "The block pair kernel").
 * Run: gcc -O2 -mavx2 tools/sqrt_div_chains.c -o /tmp/chains && /tmp/chains */
#include <immintrin.h>
#include <stdio.h>
#include <time.h>

static double now(void) {
  struct timespec t;
  clock_gettime(CLOCK_MONOTONIC, &t);
  return t.tv_sec + t.tv_nsec * 1e-9;
}

/* ns per chain step with `chains` independent chains of sqrt -> sub -> div -> add -> mul. */
static double chain(int chains, long steps) {
  __m256d a[8], one = _mm256_set1_pd(1.0000001);
  for (int i = 0; i < 8; i++) a[i] = _mm256_set1_pd(1.5 + 0.1 * i);
  double t = now();
  for (long n = 0; n < steps; n++)
    for (int i = 0; i < chains; i++) {
      __m256d r = _mm256_sqrt_pd(a[i]);
      a[i] = _mm256_div_pd(_mm256_sub_pd(one, r), r);
      a[i] = _mm256_add_pd(a[i], one);
      a[i] = _mm256_mul_pd(a[i], a[i]);
    }
  t = now() - t;
  double s = 0;
  for (int i = 0; i < 8; i++) s += a[i][0];
  if (s == 12345.0) printf("%g\n", s); /* keeps the chains live */
  return t / steps / chains * 1e9;
}

int main(void) {
  const long steps = 20000000;
  printf("ns per chain step: one chain %.2f, eight chains %.2f\n", chain(1, steps),
         chain(8, steps));
  return 0;
}
