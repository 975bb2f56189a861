#include "io/hdf5_file.h"

#include <gtest/gtest.h>

#include <filesystem>

#include "test_util.h"
#include "util/error.h"

namespace satsplat::io {
namespace {
namespace fs = std::filesystem;

fs::path FreshDir(const std::string& name) { return testing::FreshDir("hdf5", name); }

template <typename Fn>
std::string ErrorOf(Fn&& fn) {
  return testing::FileErrorOf(std::forward<Fn>(fn));
}

TEST(Hdf5File, DatasetsOfEveryTypeAndAttributesRoundTrip) {
  const fs::path path = FreshDir("types") / "t.h5";
  {
    Hdf5File f = Hdf5File::Create(path);
    f.WriteDataset<float>("a/b/floats", {2, 3}, {1.5f, -2, 3, 4, 5, 6e-30f});
    f.WriteDataset<double>("doubles", {}, {3.25});
    f.WriteDataset<std::int64_t>("a/ints", {2}, {-(std::int64_t{1} << 40), 7});
    f.WriteDataset<std::uint8_t>("a/bytes", {0}, {});
    f.WriteStrings("names", {"one", "", "drei é"});
    f.WriteAttribute("/", "s", "text");
    f.WriteAttribute("a/b/floats", "d", 2.5);
    f.WriteAttribute("a", "i", std::int64_t{-3});
    f.WriteAttribute("a", "i", std::int64_t{4});  // replaces
    f.Close();
  }
  const Hdf5File f = Hdf5File::OpenReadOnly(path);
  const auto floats = f.ReadDataset<float>("a/b/floats");
  EXPECT_EQ(floats.dims, (std::vector<std::int64_t>{2, 3}));
  EXPECT_EQ(floats.values, (std::vector<float>{1.5f, -2, 3, 4, 5, 6e-30f}));
  EXPECT_EQ(f.DatasetType("a/b/floats"), Hdf5Type::kFloat32);
  EXPECT_EQ(f.ReadDataset<double>("doubles").dims.size(), 0u);
  EXPECT_EQ(f.ReadDataset<double>("doubles").values, std::vector<double>{3.25});
  EXPECT_EQ(f.ReadDataset<std::int64_t>("a/ints").values[0], -(std::int64_t{1} << 40));
  EXPECT_EQ(f.ReadDataset<double>("a/ints").values[1], 7.0);  // numeric conversion on read
  EXPECT_EQ(f.DatasetType("a/bytes"), Hdf5Type::kUInt8);
  EXPECT_TRUE(f.ReadDataset<std::uint8_t>("a/bytes").values.empty());
  EXPECT_EQ(f.ReadStrings("names"), (std::vector<std::string>{"one", "", "drei é"}));
  EXPECT_EQ(f.ReadStringAttribute("/", "s"), "text");
  EXPECT_EQ(f.ReadDoubleAttribute("a/b/floats", "d"), 2.5);
  EXPECT_EQ(f.ReadInt64Attribute("a", "i"), 4);
  EXPECT_TRUE(f.HasAttribute("a", "i"));
  EXPECT_FALSE(f.HasAttribute("a", "nope"));
  EXPECT_FALSE(f.HasAttribute("missing/group", "i"));
  EXPECT_TRUE(f.Exists("a/b"));
  EXPECT_FALSE(f.Exists("a/c/d"));
  EXPECT_TRUE(f.IsDataset("a/ints"));
  EXPECT_FALSE(f.IsDataset("a"));
  EXPECT_EQ(f.ListDatasets("a"), (std::vector<std::string>{"b/floats", "bytes", "ints"}));
}

// Strings are written fixed-length (no global heap), except an attribute too long for an object header, which is
// written variable-length: both read back, with UTF-8 and empty values.
TEST(Hdf5File, ShortAndLongStringAttributesRoundTrip) {
  const fs::path path = FreshDir("strings") / "s.h5";
  std::string long_value(70000, 'x');
  long_value[123] = '\n';
  {
    Hdf5File f = Hdf5File::Create(path);
    f.WriteAttribute("/", "empty", "");
    f.WriteAttribute("/", "utf8", "drei é");
    f.WriteAttribute("/", "long", long_value);
    f.WriteStrings("one_empty", {""});
    f.Close();
  }
  const Hdf5File f = Hdf5File::OpenReadOnly(path);
  EXPECT_EQ(f.ReadStringAttribute("/", "empty"), "");
  EXPECT_EQ(f.ReadStringAttribute("/", "utf8"), "drei é");
  EXPECT_EQ(f.ReadStringAttribute("/", "long"), long_value);
  EXPECT_EQ(f.ReadStrings("one_empty"), std::vector<std::string>{""});
}

TEST(Hdf5File, ErrorsNameTheFileAndTheObject) {
  const fs::path dir = FreshDir("errors");
  const fs::path path = dir / "e.h5";
  {
    Hdf5File f = Hdf5File::Create(path);
    f.WriteDataset<float>("x", {2}, {1, 2});
    f.WriteAttribute("/", "s", "text");
    EXPECT_EQ(ErrorOf([&] {
                f.WriteDataset<float>("x", {2}, {1, 2});
              }),
              path.string() + ": dataset 'x' exists already");
    EXPECT_EQ(ErrorOf([&] {
                f.WriteDataset<float>("y", {3}, {1, 2});
              }),
              path.string() + ": dataset 'y': 2 values for dimensions of 3 elements");
    f.Close();
  }
  const Hdf5File f = Hdf5File::OpenReadOnly(path);
  EXPECT_EQ(ErrorOf([&] { f.ReadDataset<float>("surfels/means"); }),
            path.string() + ": no dataset 'surfels/means'");
  EXPECT_EQ(ErrorOf([&] { f.ReadInt64Attribute("/", "s"); }),
            path.string() + ": attribute 's' of '/' is not a number");
  EXPECT_EQ(ErrorOf([&] { f.ReadStringAttribute("/", "t"); }), path.string() + ": no attribute 't' on '/'");
  EXPECT_EQ(ErrorOf([&] { f.ReadStrings("x"); }), path.string() + ": dataset 'x' does not hold strings");
  EXPECT_EQ(ErrorOf([] { Hdf5File::OpenReadOnly("/nonexistent/m.h5"); }), "/nonexistent/m.h5: no such file");
}

}  // namespace
}  // namespace satsplat::io
