// Face tables (VTK node order) shared by geometry code and tests.
#pragma once

namespace hybridvr {

/// A face: 3 or 4 local node indices; the fourth is -1 for triangles.
struct Face {
  int nodes[4];
  int size() const { return nodes[3] < 0 ? 3 : 4; }
};

}  // namespace hybridvr
