// Memory read bandwidth and peak FMA rate. Bandwidth is measured the way the memory-bound kernels
// read: vectorised loads, several independent accumulators, all threads, a buffer far larger than
// the caches, and the best of three forms (one stream per thread; four streams per thread, as four
// matrix rows are read, with and without a software prefetch). The decoder's roofline (bytes read per
// token / this bandwidth) is computed against this figure.
#pragma once

#include <cstddef>

namespace mm::kernels {

// Bytes per second; best of `reps` passes (each in all three forms) over a buffer of `bytes`
// (first touched in parallel).
double measure_read_bandwidth(size_t bytes, int n_threads, int reps = 5);

// The same over memory that already exists (e.g. a mapped model file: no extra resident memory);
// whole 4 KiB blocks from the first 64-byte boundary of [data, data + bytes) are read. 0 when
// that leaves nothing.
double measure_read_bandwidth_of(const void* data, size_t bytes, int n_threads, int reps = 1);

// Peak f32 multiply-add rate of these cores with the active instruction set: FLOP/s (an FMA is
// two) of independent FMA chains in registers on every thread, best of `reps` passes. The
// compute roofline of batched decoding.
double measure_fma_rate(int n_threads, int reps = 5);

}  // namespace mm::kernels
