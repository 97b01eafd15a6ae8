// The compositing kernel compiled for avx2 (see composite_slice_kernel.h).
#define HYBRIDVR_LANES 8
#define HYBRIDVR_ISA avx2
#include "composite_slice_kernel.h"
