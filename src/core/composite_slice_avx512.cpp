// The compositing kernel compiled for avx512 (see composite_slice_kernel.h).
#define HYBRIDVR_LANES 16
#define HYBRIDVR_ISA avx512
#include "composite_slice_kernel.h"
