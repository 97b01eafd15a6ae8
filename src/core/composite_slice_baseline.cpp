// The compositing kernel compiled for baseline (see composite_slice_kernel.h).
#define HYBRIDVR_LANES 4
#define HYBRIDVR_ISA baseline
#include "composite_slice_kernel.h"
