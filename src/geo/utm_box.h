#pragma once
// An axis-aligned box in UTM metres, the one type for tile extents, cores and areas of interest.

namespace satsplat::geo {

// e0 < e1 (west, east), n0 < n1 (south, north), metres in one UTM zone.
struct UtmBox {
  double e0 = 0, n0 = 0, e1 = 0, n1 = 0;
  double Width() const { return e1 - e0; }
  double Height() const { return n1 - n0; }
  bool Contains(double e, double n) const { return e >= e0 && e <= e1 && n >= n0 && n <= n1; }
};

}  // namespace satsplat::geo
