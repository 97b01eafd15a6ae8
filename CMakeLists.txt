cmake_minimum_required(VERSION 3.18...3.31)
project(hybridvr LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

find_package(Python 3.10 COMPONENTS Interpreter Development.Module REQUIRED)
find_package(OpenMP REQUIRED COMPONENTS CXX)
execute_process(
  COMMAND "${Python_EXECUTABLE}" -m nanobind --cmake_dir
  OUTPUT_STRIP_TRAILING_WHITESPACE OUTPUT_VARIABLE nanobind_ROOT)
find_package(nanobind CONFIG REQUIRED)

option(HYBRIDVR_SANITIZE "Build the core with AddressSanitizer + UBSan" OFF)

# The core: plain C++ with no Python in it.
add_library(hybridvr_core STATIC
  src/core/cancel.cpp
  src/core/sample_store.cpp
  src/core/footprint.cpp
  src/core/rasterize.cpp
  src/core/rectilinear.cpp
  src/core/kernel.cpp
  src/core/composite.cpp
  src/core/composite_slice.cpp
  src/core/composite_slice_baseline.cpp
  src/core/stage3.cpp
  src/core/probe.cpp
)
target_include_directories(hybridvr_core PUBLIC src/core)
# The compositing kernel once more per x86 instruction set, picked at run time
# (src/core/composite_slice.h); each file is compiled with its own -m flags only.
if(CMAKE_SYSTEM_PROCESSOR MATCHES "x86_64|AMD64|amd64")
  target_sources(hybridvr_core PRIVATE src/core/composite_slice_avx2.cpp src/core/composite_slice_avx512.cpp)
  set_source_files_properties(src/core/composite_slice_avx2.cpp PROPERTIES COMPILE_OPTIONS "-mavx2")
  set_source_files_properties(src/core/composite_slice_avx512.cpp PROPERTIES
    COMPILE_OPTIONS "-mavx512f;-mavx512bw;-mavx512dq;-mavx512vl")
  target_compile_definitions(hybridvr_core PRIVATE HYBRIDVR_X86_VARIANTS=1)
else()
  target_compile_definitions(hybridvr_core PRIVATE HYBRIDVR_X86_VARIANTS=0)
endif()
set_target_properties(hybridvr_core PROPERTIES POSITION_INDEPENDENT_CODE ON)
target_link_libraries(hybridvr_core PUBLIC OpenMP::OpenMP_CXX)
target_compile_options(hybridvr_core PRIVATE -Wall -Wextra -O3 -ffp-contract=off)
if(HYBRIDVR_SANITIZE)
  target_compile_options(hybridvr_core PUBLIC -fsanitize=address,undefined -fno-omit-frame-pointer)
  target_link_options(hybridvr_core PUBLIC -fsanitize=address,undefined)
endif()

# NOMINSIZE: nanobind's default -Os made numeric kernels 2-5x slower.
option(HYBRIDVR_NOSTRIP "Keep symbols in the module (for profiling with perf)" OFF)
if(HYBRIDVR_NOSTRIP)
  set(HYBRIDVR_STRIP NOSTRIP)
endif()
nanobind_add_module(_core NB_STATIC NOMINSIZE ${HYBRIDVR_STRIP}
  src/core/bindings/module.cpp
  src/core/bindings/bind_frame.cpp
  src/core/bindings/bind_raster.cpp
  src/core/bindings/bind_store.cpp
  src/core/bindings/bind_composite.cpp
  src/core/bindings/bind_rectilinear.cpp
  src/core/bindings/bind_kernel.cpp
  src/core/bindings/bind_probe.cpp
)
target_link_libraries(_core PRIVATE hybridvr_core)
install(TARGETS _core LIBRARY DESTINATION hybridvr)
