#include "util/time.h"

#include <gtest/gtest.h>

namespace satsplat {
namespace {

TEST(UtcTime, ParsesSatNerfIsoTiffAndGdalImageryForms) {
  for (const char* s : {"20141005160138", "2014-10-05T16:01:38Z", "2014-10-05T16:01:38", "2014:10:05 16:01:38",
                        "2014-10-05 16:01:38"}) {
    const auto t = ParseUtcTime(s);
    ASSERT_TRUE(t) << s;
    EXPECT_EQ(t->Iso8601(), "2014-10-05T16:01:38Z") << s;
  }
  const auto f = ParseUtcTime("2003-10-17T19:30:30.5Z");
  ASSERT_TRUE(f);
  EXPECT_DOUBLE_EQ(f->second, 30.5);
}

TEST(UtcTime, RejectsGarbageAndImpossibleDates) {
  for (const char* s : {"", "2014", "20141305160138", "2015-02-29T00:00:00Z", "2014-10-05T25:00:00Z",
                        "2014-10-05T16:01:38+02:00", "yesterday"}) {
    EXPECT_FALSE(ParseUtcTime(s)) << s;
  }
  EXPECT_TRUE(ParseUtcTime("2016-02-29T00:00:00Z"));
}

TEST(UtcTime, PosixRoundTrip) {
  const auto t = ParseUtcTime("2014-10-05T16:01:38Z");
  ASSERT_TRUE(t);
  EXPECT_DOUBLE_EQ(t->PosixSeconds(), 1412524898.0);
  EXPECT_EQ(UtcTime::FromPosixSeconds(t->PosixSeconds()).Iso8601(), t->Iso8601());
  EXPECT_EQ(UtcTime::FromPosixSeconds(0).Iso8601(), "1970-01-01T00:00:00Z");
  EXPECT_EQ(UtcTime::FromPosixSeconds(951782400.0).Iso8601(), "2000-02-29T00:00:00Z");
}

}  // namespace
}  // namespace satsplat
