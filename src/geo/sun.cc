#include "geo/sun.h"

#include <erfa.h>
#include <erfam.h>

#include <cmath>

#include "util/error.h"

namespace satsplat::geo {

SolarPosition ComputeSolarPosition(const UtcTime& utc, double lon_deg, double lat_deg, double height_m,
                                   double dut1_s) {
  (void)height_m;  // the topocentric parallax it would enter is below 0.003 deg
  double utc1 = 0, utc2 = 0;
  if (eraDtf2d("UTC", utc.year, utc.month, utc.day, utc.hour, utc.minute, utc.second, &utc1, &utc2) < 0) {
    Fail("invalid UTC time {}", utc.Iso8601());
  }
  double tai1, tai2, tt1, tt2, ut11, ut12;
  eraUtctai(utc1, utc2, &tai1, &tai2);
  eraTaitt(tai1, tai2, &tt1, &tt2);
  eraUtcut1(utc1, utc2, dut1_s, &ut11, &ut12);

  // Earth heliocentric and barycentric position/velocity (AU, AU/day); TDB ~ TT to 2 ms.
  double pvh[2][3], pvb[2][3];
  eraEpv00(tt1, tt2, pvh, pvb);
  double sun[3] = {-pvh[0][0], -pvh[0][1], -pvh[0][2]};  // geocentric Sun, ICRS axes
  double dist = 0, unit[3];
  eraPn(sun, &dist, unit);
  // Annual aberration (the light-time displacement of the Sun is part of it).
  double v[3];
  for (int i = 0; i < 3; ++i) v[i] = pvb[1][i] / ERFA_DC;
  const double bm1 = std::sqrt(1.0 - (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]));
  double apparent[3];
  eraAb(unit, v, dist, bm1, apparent);
  // To the true equator and equinox of date.
  double rbpn[3][3], of_date[3];
  eraPnm06a(tt1, tt2, rbpn);
  eraRxp(rbpn, apparent, of_date);
  double ra = 0, dec = 0;
  eraC2s(of_date, &ra, &dec);
  const double gast = eraGst06a(ut11, ut12, tt1, tt2);
  const double ha = eraAnpm(gast + lon_deg * ERFA_DD2R - ra);
  double az = 0, el = 0;
  eraHd2ae(ha, dec, lat_deg * ERFA_DD2R, &az, &el);
  return {az * ERFA_DR2D, el * ERFA_DR2D};
}

}  // namespace satsplat::geo
