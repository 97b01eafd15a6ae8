// Classification and compositing.
#include <nanobind/stl/optional.h>
#include <nanobind/stl/pair.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <cmath>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "common.h"
#include "composite.h"
#include "stage3.h"

namespace hybridvr::bindings {

namespace {

/// The kernel-store options: the store must be additive exactly when weight_channel >= 0,
/// and then hold the value channels followed by the weight total.
void set_kernel_options(const SampleStore& store, int weight_channel, double fade_weight,
                        const std::vector<double>& value_offsets, CompositeOptions& o) {
  if (weight_channel < 0) {
    if (store.additive())
      throw std::invalid_argument("composite: the store is additive (kernel totals); pass weight_channel");
    if (!value_offsets.empty() || fade_weight != 0.0)
      throw std::invalid_argument("composite: value_offsets and fade_weight need weight_channel");
    return;
  }
  if (!store.additive()) throw std::invalid_argument("composite: weight_channel given but the store is not additive");
  if (weight_channel != store.channels() - 1)
    throw std::invalid_argument("composite: weight_channel = " + std::to_string(weight_channel) +
                                ", expected the store's last channel, " + std::to_string(store.channels() - 1));
  if (o.color_channel >= weight_channel || o.opacity_channel >= weight_channel)
    throw std::invalid_argument("composite: colour and opacity channels must come before weight_channel");
  if (!value_offsets.empty() && value_offsets.size() != size_t(weight_channel))
    throw std::invalid_argument("composite: " + std::to_string(value_offsets.size()) + " value_offsets for " +
                                std::to_string(weight_channel) + " value channels");
  if (!(fade_weight >= 0.0) || !std::isfinite(fade_weight))
    throw std::invalid_argument("composite: fade_weight must be a finite number >= 0");
  o.weight_channel = weight_channel;
  o.fade_weight = fade_weight;
  for (size_t c = 0; c < value_offsets.size(); ++c) o.value_offset[c] = value_offsets[c];
}

nb::tuple composite_store(SampleStore& store_arg, const nb::dict& frame_dict, const CArray<float, nb::shape<-1, 3>>& color_table,
                          std::pair<double, double> color_domain, const CArray<float, nb::ndim<1>>& opacity_table,
                          std::pair<double, double> opacity_domain, int color_channel, int opacity_channel,
                          double unit_distance, double early_termination,
                          std::optional<CArray<double, nb::ndim<2>>> background_depth,
                          std::optional<CArray<int32_t, nb::ndim<1>>> tiles, int weight_channel, double fade_weight,
                          const std::vector<double>& value_offsets,
                          std::optional<std::vector<const Stage3Work*>> works,
                          std::optional<CArray<uint8_t, nb::ndim<1>>> quarters,
                          std::optional<CArray<int32_t, nb::ndim<3>>> slice_range) {
  const SampleStore& store = store_arg;
  SampleStore* writable = &store_arg;
  const Frame frame = frame_from_dict(frame_dict);
  if (frame.width != store.width() || frame.height != store.height() || frame.samples != store.samples())
    throw std::invalid_argument("composite: frame and sample store sizes differ");
  if (color_channel >= store.channels() || opacity_channel >= store.channels())
    throw std::invalid_argument("composite: channel index beyond the store's channels");
  CompositeOptions o;
  o.color = table_from(color_table.data(), color_table.size(), color_domain, 3);
  o.opacity = table_from(opacity_table.data(), opacity_table.size(), opacity_domain, 1);
  o.color_channel = color_channel;
  o.opacity_channel = opacity_channel;
  o.unit_distance = unit_distance;
  o.early_termination = early_termination;
  set_kernel_options(store, weight_channel, fade_weight, value_offsets, o);
  if (background_depth) {
    if (background_depth->shape(0) != size_t(frame.height) || background_depth->shape(1) != size_t(frame.width))
      throw std::invalid_argument("composite: background_depth must be (height, width)");
    o.background_depth = background_depth->data();
  }
  if (slice_range) {
    if (slice_range->shape(0) != size_t(frame.height) || slice_range->shape(1) != size_t(frame.width) ||
        slice_range->shape(2) != 2)
      throw std::invalid_argument("composite: slice_range must be (height, width, 2)");
    o.slice_range = slice_range->data();
  }
  std::vector<int32_t> tile_list;
  if (tiles) tile_list.assign(tiles->data(), tiles->data() + tiles->size());
  for (int32_t t : tile_list)
    if (t < 0 || t >= store.num_tiles()) throw std::invalid_argument("composite: tile index out of range");
  std::vector<uint8_t> quarter_list;
  if (quarters) {
    if (!works || !tiles || quarters->size() != tile_list.size())
      throw std::invalid_argument("composite: quarters needs works and one mask per tile of `tiles`");
    quarter_list.assign(quarters->data(), quarters->data() + quarters->size());
  }
  std::vector<float> rgba(size_t(frame.width) * frame.height * 4, 0.0f);
  CompositeStats stats;
  Stage3Stats stage3;
  if (works) {
    if (!tiles) {
      tile_list.resize(store.num_tiles());
      for (int t = 0; t < store.num_tiles(); ++t) tile_list[t] = t;
    }
    run_cancellable([&] {
      stage3_composite(*works, tile_list, quarters ? &quarter_list : nullptr, frame, o, *writable, rgba.data(), stage3);
      return 0;
    });
    stats = stage3.composite;
  } else {
    run_cancellable([&] {
      composite(store, frame, o, tiles ? &tile_list : nullptr, rgba.data(), stats);
      return 0;
    });
  }
  nb::dict d;
  d["samples_written"] = stage3.counts.written;
  d["kernel_updates"] = stage3.counts.updates;
  d["overlapping_writes"] = stage3.counts.overlaps;
  d["samples_composited"] = stats.samples_composited;
  d["samples_nan"] = stats.samples_nan;
  d["rays_terminated_early"] = stats.rays_terminated_early;
  return nb::make_tuple(to_numpy(std::move(rgba), {size_t(frame.height), size_t(frame.width), 4}), d);
}

nb::ndarray<nb::numpy, float> corrected_opacity(const CArray<float, nb::ndim<1>>& x) {
  std::vector<float> out(x.size());
  corrected_opacity_lanes(x.data(), out.data(), int64_t(x.size()));
  return to_numpy(std::move(out), {x.size()});
}

}  // namespace

void bind_composite(nb::module_& m) {
  m.attr("STAGE3_WINDOW") = kStage3Window;
  m.def("simd_level", [] { return std::string(simd_level_name(simd_level())); },
        "The compositing kernel's instruction set: 'baseline' (SSE2), 'avx2' or 'avx512' (the widest the "
        "processor has, capped by HYBRIDVR_SIMD=baseline|avx2 in the environment).");
  m.def("one_minus_exp_neg", &corrected_opacity, nb::arg("x").noconvert(),
        "1 - exp(-x) per element (float32, x >= 0) as the compositing kernel computes it (a test hook).");
  nb::class_<Stage3Work>(m, "Stage3Work", "Items of one sampler for stage 3 (see composite's `works`).")
      .def_prop_ro("size", [](const Stage3Work& w) { return int64_t(w.footprints.size()); });
  m.def("composite", &composite_store, nb::arg("store"), nb::arg("frame"), nb::arg("color_table"),
        nb::arg("color_domain"), nb::arg("opacity_table"), nb::arg("opacity_domain"), nb::arg("color_channel"),
        nb::arg("opacity_channel"), nb::arg("unit_distance"), nb::arg("early_termination"),
        nb::arg("background_depth").none() = nb::none(), nb::arg("tiles").none() = nb::none(), nb::kw_only(),
        nb::arg("weight_channel") = -1, nb::arg("fade_weight") = 0.0,
        nb::arg("value_offsets") = std::vector<double>(), nb::arg("works").none() = nb::none(),
        nb::arg("quarters").none() = nb::none(), nb::arg("slice_range").none() = nb::none(),
        "Classifies and composites front to back; returns (rgba (H, W, 4) float32, stats). For a kernel "
        "(additive) store pass weight_channel (its last channel, sum(w)), value_offsets (one per value channel, "
        "added back after dividing by sum(w)) and fade_weight (kernel_boundary_weight x w(0); 0: no fade). With "
        "`works` (from raster_work, direct_work, kernel_work) this is stage 3 fused with compositing: the works are "
        "sampled over `tiles` window by window in depth, rays that are done are not sampled further, and each "
        "window's bricks are freed once composited. `quarters` (uint8, one mask per tile, bit 2 * (y >= 8) + (x >= 8)) "
        "limits a tile to the quarters this rank owns; the other pixels stay 0. `slice_range` (int32, (H, W, 2)) "
        "composites only slices [first, last) of each ray (clip planes).");
}

}  // namespace hybridvr::bindings
