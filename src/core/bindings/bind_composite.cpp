// Classification and compositing.
#include <nanobind/stl/optional.h>
#include <nanobind/stl/pair.h>
#include <nanobind/stl/string.h>
#include <nanobind/stl/vector.h>

#include <cmath>
#include <memory>
#include <optional>
#include <stdexcept>
#include <string>
#include <vector>

#include "common.h"
#include "composite.h"
#include "stage3.h"

namespace hybridvr::bindings {

namespace {

/// The transfer function as compositing reads it, built once per frame: its own copies
/// of the colour and opacity tables and the classification tables made from them.
class TransferTables {
 public:
  TransferTables(const CArray<float, nb::shape<-1, 3>>& color_table, std::pair<double, double> color_domain,
                 const CArray<float, nb::ndim<1>>& opacity_table, std::pair<double, double> opacity_domain)
      : color_entries_(color_table.data(), color_table.data() + color_table.size()),
        opacity_entries_(opacity_table.data(), opacity_table.data() + opacity_table.size()) {
    if (color_table.shape(0) < 1 || opacity_table.shape(0) < 1)
      throw std::invalid_argument("TransferTables: the colour and opacity tables need at least one entry");
    for (const auto& [name, domain] : {std::pair{"color_domain", color_domain}, std::pair{"opacity_domain", opacity_domain}})
      if (!(std::isfinite(domain.first) && std::isfinite(domain.second) && domain.first <= domain.second))
        throw std::invalid_argument(std::string("TransferTables: ") + name + " must be finite with lo <= hi");
    for (float a : opacity_entries_)
      if (!(a >= 0.0f && a <= 1.0f)) throw std::invalid_argument("TransferTables: opacity entries must lie in [0, 1]");
    classify_ = std::make_unique<ClassifyTables>(table_from(color_entries_.data(), color_entries_.size(), color_domain, 3),
                                                 table_from(opacity_entries_.data(), opacity_entries_.size(), opacity_domain, 1));
  }
  const ClassifyTables& classify() const { return *classify_; }
  int color_size() const { return int(color_entries_.size() / 3); }
  int opacity_size() const { return int(opacity_entries_.size()); }

 private:
  std::vector<float> color_entries_, opacity_entries_;
  std::unique_ptr<ClassifyTables> classify_;  // points into the entries above
};

/// CompositeOptions with what they point to: the tables (kept alive through the Python
/// object) and a copy of the background depth.
class BoundCompositeOptions {
 public:
  BoundCompositeOptions(nb::object tables, int color_channel, int opacity_channel, double unit_distance,
                        double early_termination, std::optional<CArray<double, nb::ndim<2>>> background_depth,
                        std::optional<CArray<int32_t, nb::ndim<3>>> slice_range, int weight_channel,
                        double fade_weight, const std::vector<double>& value_offsets)
      : tables_object_(std::move(tables)) {
    const TransferTables& t = nb::cast<const TransferTables&>(tables_object_);
    if (color_channel < 0 || opacity_channel < 0 || color_channel >= kMaxChannels || opacity_channel >= kMaxChannels)
      throw std::invalid_argument("CompositeOptions: colour and opacity channels must lie in [0, " +
                                  std::to_string(kMaxChannels) + ")");
    if (!(unit_distance > 0.0) || !std::isfinite(unit_distance))
      throw std::invalid_argument("CompositeOptions: unit_distance must be finite and > 0");
    if (!(early_termination > 0.0 && early_termination <= 1.0))
      throw std::invalid_argument("CompositeOptions: early_termination must lie in (0, 1]");
    o_.tables = &t.classify();
    o_.color_channel = color_channel, o_.opacity_channel = opacity_channel;
    o_.unit_distance = unit_distance, o_.early_termination = early_termination;
    if (weight_channel >= 0) {
      if (color_channel >= weight_channel || opacity_channel >= weight_channel)
        throw std::invalid_argument("CompositeOptions: colour and opacity channels must come before weight_channel");
      if (!value_offsets.empty() && value_offsets.size() != size_t(weight_channel))
        throw std::invalid_argument("CompositeOptions: " + std::to_string(value_offsets.size()) + " value_offsets for " +
                                    std::to_string(weight_channel) + " value channels");
      if (!(fade_weight >= 0.0) || !std::isfinite(fade_weight))
        throw std::invalid_argument("CompositeOptions: fade_weight must be a finite number >= 0");
      o_.weight_channel = weight_channel, o_.fade_weight = fade_weight;
      for (size_t c = 0; c < value_offsets.size(); ++c) o_.value_offset[c] = value_offsets[c];
    } else if (!value_offsets.empty() || fade_weight != 0.0) {
      throw std::invalid_argument("CompositeOptions: value_offsets and fade_weight need weight_channel");
    }
    if (background_depth) {
      depth_height_ = int(background_depth->shape(0)), depth_width_ = int(background_depth->shape(1));
      depth_.assign(background_depth->data(), background_depth->data() + background_depth->size());
    }
    if (slice_range) {
      if (slice_range->shape(2) != 2) throw std::invalid_argument("CompositeOptions: slice_range must be (height, width, 2)");
      range_height_ = int(slice_range->shape(0)), range_width_ = int(slice_range->shape(1));
      range_.assign(slice_range->data(), slice_range->data() + slice_range->size());
    }
  }

  /// The options for compositing `store` in `frame`, checked against both.
  const CompositeOptions& for_store(const SampleStore& store, const Frame& frame, const char* who) {
    if (frame.width != store.width() || frame.height != store.height() || frame.samples != store.samples())
      throw std::invalid_argument(std::string(who) + ": frame and sample store sizes differ");
    if (o_.color_channel >= store.channels() || o_.opacity_channel >= store.channels())
      throw std::invalid_argument(std::string(who) + ": colour or opacity channel beyond the store's channels");
    if (store.additive() != (o_.weight_channel >= 0))
      throw std::invalid_argument(std::string(who) + (store.additive() ? ": the store is additive (kernel totals); the "
                                                                         "options need weight_channel"
                                                                       : ": weight_channel given but the store is not additive"));
    if (o_.weight_channel >= 0 && o_.weight_channel != store.channels() - 1)
      throw std::invalid_argument(std::string(who) + ": weight_channel = " + std::to_string(o_.weight_channel) +
                                  ", expected the store's last channel, " + std::to_string(store.channels() - 1));
    if (!depth_.empty() && (depth_height_ != frame.height || depth_width_ != frame.width))
      throw std::invalid_argument(std::string(who) + ": background_depth must be (height, width) of the frame");
    if (!range_.empty() && (range_height_ != frame.height || range_width_ != frame.width))
      throw std::invalid_argument(std::string(who) + ": slice_range must be (height, width, 2) of the frame");
    o_.background_depth = depth_.empty() ? nullptr : depth_.data();
    o_.slice_range = range_.empty() ? nullptr : range_.data();
    return o_;
  }

 private:
  nb::object tables_object_;
  CompositeOptions o_;
  std::vector<double> depth_;
  std::vector<int32_t> range_;  // per pixel [first, last) slices kept by clip planes
  int depth_height_ = 0, depth_width_ = 0, range_height_ = 0, range_width_ = 0;
};

std::vector<int32_t> checked_tiles(const SampleStore& store, std::optional<CArray<int32_t, nb::ndim<1>>> tiles,
                                   const char* who) {
  std::vector<int32_t> list;
  if (tiles) {
    list.assign(tiles->data(), tiles->data() + tiles->size());
    for (int32_t t : list)
      if (t < 0 || t >= store.num_tiles()) throw std::invalid_argument(std::string(who) + ": tile index out of range");
  } else {
    list.resize(store.num_tiles());
    for (int t = 0; t < store.num_tiles(); ++t) list[t] = t;
  }
  return list;
}

nb::dict composite_stats(const CompositeStats& stats, const SampleCounts* counts) {
  nb::dict d;
  d["samples_written"] = counts ? counts->written : 0;
  d["kernel_updates"] = counts ? counts->updates : 0;
  d["overlapping_writes"] = counts ? counts->overlaps : 0;
  d["samples_composited"] = stats.samples_composited;
  d["samples_nan"] = stats.samples_nan;
  d["rays_terminated_early"] = stats.rays_terminated_early;
  return d;
}

nb::tuple composite_store(const SampleStore& store, const Frame& frame, BoundCompositeOptions& bound,
                          std::optional<CArray<int32_t, nb::ndim<1>>> tiles) {
  const CompositeOptions& o = bound.for_store(store, frame, "composite");
  const std::vector<int32_t> tile_list = checked_tiles(store, tiles, "composite");
  std::vector<float> rgba(size_t(frame.width) * frame.height * 4, 0.0f);
  CompositeStats stats;
  run_cancellable([&] {
    composite(store, frame, o, &tile_list, rgba.data(), stats);
    return 0;
  });
  return nb::make_tuple(to_numpy(std::move(rgba), {size_t(frame.height), size_t(frame.width), 4}),
                        composite_stats(stats, nullptr));
}

nb::tuple stage3_composite_store(const std::vector<const Stage3Work*>& works, SampleStore& store, const Frame& frame,
                                 BoundCompositeOptions& bound, std::optional<CArray<int32_t, nb::ndim<1>>> tiles,
                                 std::optional<CArray<uint8_t, nb::ndim<1>>> quarters) {
  const CompositeOptions& o = bound.for_store(store, frame, "stage3_composite");
  const std::vector<int32_t> tile_list = checked_tiles(store, tiles, "stage3_composite");
  std::vector<uint8_t> quarter_list;
  if (quarters) {
    if (!tiles || quarters->size() != tile_list.size())
      throw std::invalid_argument("stage3_composite: quarters needs one mask per tile of `tiles`");
    quarter_list.assign(quarters->data(), quarters->data() + quarters->size());
  }
  std::vector<float> rgba(size_t(frame.width) * frame.height * 4, 0.0f);
  Stage3Stats stage3;
  run_cancellable([&] {
    stage3_composite(works, tile_list, quarters ? &quarter_list : nullptr, frame, o, store, rgba.data(), stage3);
    return 0;
  });
  return nb::make_tuple(to_numpy(std::move(rgba), {size_t(frame.height), size_t(frame.width), 4}),
                        composite_stats(stage3.composite, &stage3.counts));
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
  nb::class_<TransferTables>(m, "TransferTables",
                             "A transfer function's colour (n, 3) and opacity (m,) tables over their domains, as "
                             "compositing classifies with them; build once per frame (TransferFunction.tables gives the "
                             "arrays).")
      .def(nb::init<const CArray<float, nb::shape<-1, 3>>&, std::pair<double, double>, const CArray<float, nb::ndim<1>>&,
                    std::pair<double, double>>(),
           nb::arg("color_table"), nb::arg("color_domain"), nb::arg("opacity_table"), nb::arg("opacity_domain"))
      .def_prop_ro("color_size", &TransferTables::color_size)
      .def_prop_ro("opacity_size", &TransferTables::opacity_size);
  nb::class_<BoundCompositeOptions>(m, "CompositeOptions",
                                    "How a frame is classified and composited: the tables, the store channels of colour "
                                    "and opacity, the unit distance of the opacity, the termination opacity, an optional "
                                    "(height, width) background depth (samples at or beyond it are dropped), an optional "
                                    "(height, width, 2) int32 slice_range, per ray the slices [first, last) kept by clip "
                                    "planes (the others are not composited), and for a "
                                    "kernel (additive) store the weight channel (its last, sum(w)), value_offsets (one "
                                    "per value channel, added back after dividing by sum(w)) and fade_weight "
                                    "(kernel_boundary_weight x w(0); 0: no fade).")
      .def(nb::init<nb::object, int, int, double, double, std::optional<CArray<double, nb::ndim<2>>>,
                    std::optional<CArray<int32_t, nb::ndim<3>>>, int, double, const std::vector<double>&>(),
           nb::arg("tables"), nb::kw_only(), nb::arg("color_channel") = 0, nb::arg("opacity_channel") = 0,
           nb::arg("unit_distance") = 1.0, nb::arg("early_termination") = 0.995,
           nb::arg("background_depth").none() = nb::none(), nb::arg("slice_range").none() = nb::none(),
           nb::arg("weight_channel") = -1,
           nb::arg("fade_weight") = 0.0, nb::arg("value_offsets") = std::vector<double>());
  m.def("composite", &composite_store, nb::arg("store"), nb::arg("frame"), nb::arg("options"),
        nb::arg("tiles").none() = nb::none(),
        "Classifies and composites the store's samples front to back over `tiles` (None: all); returns (rgba (H, W, 4) "
        "float32, stats). Pixels of other tiles stay 0.");
  m.def("stage3_composite", &stage3_composite_store, nb::arg("works"), nb::arg("store"), nb::arg("frame"),
        nb::arg("options"), nb::arg("tiles").none() = nb::none(), nb::arg("quarters").none() = nb::none(),
        "Stage 3 fused with compositing: the works (from raster_work, direct_work, kernel_work) are sampled into "
        "`store` over `tiles` (None: all) window by window in depth and composited with the store's own samples; rays "
        "that are done are not sampled further, and each window's bricks are freed once composited. `quarters` (uint8, "
        "one mask per tile, bit 2 * (y >= 8) + (x >= 8)) limits a tile to the quarters this rank owns; the other pixels "
        "stay 0. Returns (rgba (H, W, 4) float32, stats).");
}

}  // namespace hybridvr::bindings
