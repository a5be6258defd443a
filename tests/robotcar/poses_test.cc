// VO chaining, INS and GPS readers, UTM zones and the local metric frame.
#include <gtest/gtest.h>

#include <cmath>
#include <sstream>

#include "robotcar/geo.h"
#include "robotcar/gps.h"
#include "robotcar/ins.h"
#include "robotcar/tiny_traversal.h"
#include "robotcar/vo.h"
#include "testing/test_util.h"

namespace bipm {
namespace {

using testing::DumpProblems;
using testing::HasProblem;

namespace fs = std::filesystem;
using testing::ThrowsInputError;
using testing::WriteText;

// Row text with comma-separated field `index` replaced.
std::string ReplaceField(const std::string& row, size_t index, const std::string& value) {
  std::vector<std::string> fields;
  std::stringstream in(row.substr(0, row.find('\n')));
  std::string field;
  while (std::getline(in, field, ',')) fields.push_back(field);
  fields.at(index) = value;
  std::string out;
  for (size_t i = 0; i < fields.size(); ++i) out += (i ? "," : "") + fields[i];
  return out + "\n";
}

const char kVoHeader[] = "source_timestamp,destination_timestamp,x,y,z,roll,pitch,yaw\n";

// ---------------------------------------------------------------- VO

TEST(Vo, ChainsLikeTheSdk) {
  testing::TempDir dir;
  const fs::path file = dir.path() / "vo.csv";
  const std::vector<std::array<double, 6>> rel = {{1.0, 0.1, 0.0, 0.01, 0.02, 0.1},
                                                  {0.9, -0.1, 0.05, -0.02, 0.0, 0.2},
                                                  {1.1, 0.0, 0.0, 0.0, 0.01, -0.3}};
  std::ostringstream text;
  text << kVoHeader;
  const std::vector<int64_t> t = {1000, 2000, 3000, 4000};
  for (size_t k = 0; k < rel.size(); ++k) {
    text << t[k + 1] << "," << t[k];
    for (double v : rel[k]) text << "," << v;
    text << "\n";
  }
  WriteText(file, text.str());
  const VoData vo = ReadVo(file);
  EXPECT_TRUE(vo.problems.empty()) << DumpProblems(vo.problems);
  ASSERT_EQ(vo.rows.size(), 3u);
  EXPECT_EQ(vo.rows[1].line, 3);
  ASSERT_EQ(vo.trajectory.timestamps(), t);
  Pose expected = Pose::Identity();
  EXPECT_TRUE(vo.trajectory.poses()[0].isApprox(expected));
  for (size_t k = 0; k < rel.size(); ++k) {
    expected = expected * PoseFromXyzRpy(rel[k]);
    EXPECT_LT((vo.trajectory.poses()[k + 1].matrix() - expected.matrix()).norm(), 1e-12) << k;
  }
  // Row k is vehicle_{destination}_from_vehicle_{source}.
  const auto relative = vo.trajectory.Relative(2000, 3000);
  ASSERT_TRUE(relative);
  EXPECT_LT((relative->matrix() - PoseFromXyzRpy(rel[1]).matrix()).norm(), 1e-12);
  EXPECT_TRUE(vo.break_rows.empty());
  EXPECT_TRUE(vo.Continuous(1000, 4000));
  EXPECT_FALSE(vo.Continuous(1000, 4001));
}

TEST(Vo, BadRowsAndBreaksAreProblemsWithLines) {
  testing::TempDir dir;
  const fs::path file = dir.path() / "vo.csv";
  WriteText(file, std::string(kVoHeader) +
                      "2000,1000,1,0,0,0,0,0\n"    // 2 ok
                      "3000,2000,1,0,0,0,0\n"      // 3 seven fields
                      "3000,2000,1,0,nan,0,0,0\n"  // 4 NaN
                      "3000,2000,1,0,0,inf,0,0\n"  // 5 inf
                      "3000,2000,1,0,0,0,0,0\n"    // 6 ok
                      "3000,2000,1,0,0,0,0,0\n"    // 7 duplicate source
                      "2500,2400,1,0,0,0,0,0\n"    // 8 backwards
                      "3500,3600,1,0,0,0,0,0\n"    // 9 source not newer
                      "abc,3000,1,0,0,0,0,0\n"     // 10 not an integer
                      "5000,4000,2,0,0,0,0,0\n"    // 11 ok, chain break (4000 != 3000)
                      "6000,5000,1,0,0,0,0,0\n");  // 12 ok
  const VoData vo = ReadVo(file);
  const std::string f = file.string();
  EXPECT_TRUE(HasProblem(vo.problems, f, 3, "expected 8")) << DumpProblems(vo.problems);
  EXPECT_TRUE(HasProblem(vo.problems, f, 4, "'z'")) << DumpProblems(vo.problems);
  EXPECT_TRUE(HasProblem(vo.problems, f, 5, "'roll'")) << DumpProblems(vo.problems);
  EXPECT_TRUE(HasProblem(vo.problems, f, 7, "repeats")) << DumpProblems(vo.problems);
  EXPECT_TRUE(HasProblem(vo.problems, f, 8, "not monotonic")) << DumpProblems(vo.problems);
  EXPECT_TRUE(HasProblem(vo.problems, f, 9, "not newer")) << DumpProblems(vo.problems);
  EXPECT_TRUE(HasProblem(vo.problems, f, 10, "not integers")) << DumpProblems(vo.problems);
  EXPECT_TRUE(HasProblem(vo.problems, f, 11, "chain break")) << DumpProblems(vo.problems);
  EXPECT_EQ(vo.problems.size(), 8u) << DumpProblems(vo.problems);
  ASSERT_EQ(vo.rows.size(), 4u);
  ASSERT_EQ(vo.break_rows, std::vector<size_t>{2});
  EXPECT_EQ(vo.rows[2].line, 11);
  EXPECT_EQ(vo.trajectory.timestamps(), (std::vector<int64_t>{1000, 2000, 3000, 5000, 6000}));
  // The chain continues through the break as the SDK's does.
  EXPECT_NEAR(vo.trajectory.poses().back().translation().x(), 5.0, 1e-12);
  EXPECT_TRUE(vo.Continuous(1000, 3000));
  EXPECT_TRUE(vo.Continuous(5000, 6000));
  EXPECT_FALSE(vo.Continuous(2000, 5500));
  EXPECT_FALSE(vo.Continuous(4000, 4500));
}

TEST(Vo, StructuralFaultsThrow) {
  testing::TempDir dir;
  const fs::path missing = dir.path() / "vo.csv";
  EXPECT_TRUE(ThrowsInputError([&] { ReadVo(missing); }, {missing.string(), "missing"}));
  const fs::path empty = dir.path() / "empty.csv";
  WriteText(empty, "\n\n");
  EXPECT_TRUE(ThrowsInputError([&] { ReadVo(empty); }, {empty.string(), "empty"}));
  const fs::path headerless = dir.path() / "headerless.csv";
  WriteText(headerless, "2000,1000,1,0,0,0,0,0\n");
  EXPECT_TRUE(
      ThrowsInputError([&] { ReadVo(headerless); }, {headerless.string() + ":1:", "no header"}));
  const fs::path wrong = dir.path() / "wrong.csv";
  WriteText(wrong, "source_timestamp,destination_timestamp,x,y,z,roll,pitch\n");
  EXPECT_TRUE(ThrowsInputError([&] { ReadVo(wrong); }, {wrong.string() + ":1:", "'yaw'"}));
  const fs::path junk = dir.path() / "junk.csv";
  WriteText(junk, std::string(kVoHeader) + "a,b,c,d,e,f,g,h\n");
  EXPECT_TRUE(ThrowsInputError([&] { ReadVo(junk); }, {junk.string(), "no valid VO rows"}));
}

// ---------------------------------------------------------------- geo

TEST(Geo, ParsesUtmZones) {
  auto zone = ParseUtmZone("30U");
  ASSERT_TRUE(zone);
  EXPECT_EQ(zone->zone, 30);
  EXPECT_TRUE(zone->northern);
  zone = ParseUtmZone(" 56 H ");
  ASSERT_TRUE(zone);
  EXPECT_EQ(zone->zone, 56);
  EXPECT_FALSE(zone->northern);
  zone = ParseUtmZone("31");
  ASSERT_TRUE(zone);
  EXPECT_TRUE(zone->northern);
  for (const char* bad : {"", "U", "0U", "61U", "30I", "30UU", "123", "30A", "-3U"}) {
    EXPECT_FALSE(ParseUtmZone(bad)) << bad;
  }
}

TEST(Geo, UtmOfOxfordMatchesKnownValues) {
  // Carfax Tower, Oxford: 51.75197 N, 1.25768 W is about 620000 E 5734500 N in 30U.
  const auto utm = GeodeticToUtm(51.75197, -1.25768, *ParseUtmZone("30U"));
  ASSERT_TRUE(utm);
  EXPECT_NEAR(utm->easting, 620000, 1500);
  EXPECT_NEAR(utm->northing, 5734500, 1500);
  // The central meridian of zone 30 (3 W) has easting 500000 exactly.
  const auto meridian = GeodeticToUtm(51.0, -3.0, *ParseUtmZone("30U"));
  ASSERT_TRUE(meridian);
  EXPECT_NEAR(meridian->easting, 500000.0, 1e-6);
  EXPECT_FALSE(GeodeticToUtm(91.0, 0.0, *ParseUtmZone("30U")));
}

TEST(Geo, LocalFrameMetresMatchArcLengths) {
  const LocalFrame frame(51.76, -1.26, 100.0);
  // One arc-second at 51.76 N on WGS84: latitude 30.91 m (meridian radius
  // 6.3749e6 m), longitude 19.18 m (prime-vertical radius 6.3913e6 m * cos).
  const Eigen::Vector3d north = frame.Ned(51.76 + 1.0 / 3600, -1.26, 100.0);
  EXPECT_NEAR(north.x(), 30.92, 0.05);
  EXPECT_NEAR(north.y(), 0.0, 1e-6);
  const Eigen::Vector3d east = frame.Enu(51.76, -1.26 + 1.0 / 3600, 100.0);
  EXPECT_NEAR(east.x(), 19.18, 0.05);
  const Eigen::Vector3d up = frame.Enu(51.76, -1.26, 110.0);
  EXPECT_NEAR(up.z(), 10.0, 1e-6);
  EXPECT_NEAR(frame.Ned(51.76, -1.26, 110.0).z(), -10.0, 1e-6);
  EXPECT_THROW(LocalFrame(95.0, 0.0, 0.0), Error);
}

// ---------------------------------------------------------------- INS

TEST(Ins, PosesAreSdkPosesWithExtrinsicsApplied) {
  testing::TempDir dir;
  const fs::path file = dir.path() / "ins.csv";
  std::string text = testing::kInsHeader;
  text += testing::InsRowText(1000, 51.7600, -1.2600, 100.0, 0.01, -0.02, 0.3);
  text += testing::InsRowText(2000, 51.7601, -1.2601, 101.0, 0.02, -0.01, 0.4);
  text += testing::InsRowText(3000, 51.7602, -1.2603, 101.5, 0.00, 0.00, 0.5);
  WriteText(file, text);
  const Pose vehicle_from_ins = PoseFromXyzRpy(-1.7132, 0.1181, 1.1948, -0.0125, 0.0400, 0.0050);
  const InsData ins = ReadIns(file, vehicle_from_ins);
  EXPECT_TRUE(ins.problems.empty()) << DumpProblems(ins.problems);
  ASSERT_EQ(ins.rows.size(), 3u);
  EXPECT_EQ(ins.zone.zone, 30);
  EXPECT_EQ(ins.rows[2].line, 4);
  EXPECT_EQ(ins.rows_not_good, 0u);
  std::vector<Pose> utm_from_vehicle;
  for (const auto& row : ins.rows) {
    utm_from_vehicle.push_back(
        PoseFromXyzRpy(row.northing, row.easting, row.down, row.roll, row.pitch, row.yaw) *
        vehicle_from_ins.inverse());
  }
  EXPECT_LT((ins.utm_from_world.matrix() - utm_from_vehicle[0].matrix()).norm(), 1e-9);
  for (size_t k = 0; k < 3; ++k) {
    const Pose expected = utm_from_vehicle[0].inverse() * utm_from_vehicle[k];
    EXPECT_LT((ins.trajectory.poses()[k].matrix() - expected.matrix()).norm(), 1e-6) << k;
  }
  EXPECT_TRUE(ins.trajectory.poses()[0].isApprox(Pose::Identity()));
  // The INS point itself moves by the UTM displacement of the rows.
  const Eigen::Vector3d ins_origin_in_vehicle = vehicle_from_ins.translation();
  const Eigen::Vector3d moved =
      ins.utm_from_world * ins.trajectory.poses()[1] * ins_origin_in_vehicle;
  EXPECT_NEAR(moved.x(), ins.rows[1].northing, 1e-6);
  EXPECT_NEAR(moved.y(), ins.rows[1].easting, 1e-6);
  ASSERT_TRUE(ins.local_frame);
  EXPECT_DOUBLE_EQ(ins.local_frame->latitude0(), 51.76);
}

TEST(Ins, BadRowsAreProblemsWithLines) {
  testing::TempDir dir;
  const fs::path file = dir.path() / "ins.csv";
  std::string text = testing::kInsHeader;
  text += testing::InsRowText(1000, 51.76, -1.26, 100, 0, 0, 0);  // 2
  text += "2000,INS_SOLUTION_GOOD,51.76,-1.26,100\n";             // 3 short
  std::string nan_row = testing::InsRowText(2000, 51.76, -1.26, 100, 0, 0, 0);
  nan_row.replace(nan_row.rfind(",0\n"), 3, ",nan\n");  // yaw = nan
  text += nan_row;                                      // 4
  text += ReplaceField(testing::InsRowText(2000, 51.76, -1.26, 100, 0, 0, 0), 8, "30Q!");  // 5 zone
  text += testing::InsRowText(1000, 51.76, -1.26, 100, 0, 0, 0);  // 6 duplicate
  text += testing::InsRowText(500, 51.76, -1.26, 100, 0, 0, 0);   // 7 backwards
  std::string bad_lat = testing::InsRowText(2500, 51.76, -1.26, 100, 0, 0, 0);
  bad_lat.replace(bad_lat.find("51.76"), 5, "151.7");
  text += bad_lat;  // 8 latitude
  std::string off = testing::InsRowText(3000, 51.7601, -1.26, 100, 0, 0, 0);
  off = ReplaceField(off, 5, "9999999");  // 9 northing off
  text += off;
  std::string status = testing::InsRowText(4000, 51.7602, -1.26, 100, 0, 0, 0);
  status.replace(status.find("INS_SOLUTION_GOOD"), 17, "INS_ALIGNING");
  text += status;  // 10 kept
  WriteText(file, text);
  const InsData ins = ReadIns(file, Pose::Identity());
  const std::string f = file.string();
  EXPECT_TRUE(HasProblem(ins.problems, f, 3, "expected 15")) << DumpProblems(ins.problems);
  EXPECT_TRUE(HasProblem(ins.problems, f, 4, "'yaw'")) << DumpProblems(ins.problems);
  EXPECT_TRUE(HasProblem(ins.problems, f, 5, "utm_zone")) << DumpProblems(ins.problems);
  EXPECT_TRUE(HasProblem(ins.problems, f, 6, "repeats")) << DumpProblems(ins.problems);
  EXPECT_TRUE(HasProblem(ins.problems, f, 7, "not monotonic")) << DumpProblems(ins.problems);
  EXPECT_TRUE(HasProblem(ins.problems, f, 8, "out of range")) << DumpProblems(ins.problems);
  EXPECT_TRUE(HasProblem(ins.problems, f, 9, "disagree")) << DumpProblems(ins.problems);
  EXPECT_EQ(ins.problems.size(), 7u) << DumpProblems(ins.problems);
  ASSERT_EQ(ins.rows.size(), 3u);
  EXPECT_EQ(ins.rows_not_good, 1u);
  EXPECT_EQ(ins.rows.back().status, "INS_ALIGNING");
}

TEST(Ins, ZoneCrossingIsReprojectedIntoTheFirstZone) {
  // Driving east across 0 deg longitude (zone 30 -> 31) at 51.5 N.
  testing::TempDir dir;
  const fs::path file = dir.path() / "ins.csv";
  std::string text = testing::kInsHeader;
  const std::vector<double> longitudes = {-0.0004, -0.0002, 0.0002, 0.0004};
  for (size_t i = 0; i < longitudes.size(); ++i) {
    text += testing::InsRowText(1000 * (i + 1), 51.5, longitudes[i], 50, 0, 0, 0,
                                longitudes[i] < 0 ? "30U" : "31U");
  }
  WriteText(file, text);
  const InsData ins = ReadIns(file, Pose::Identity());
  ASSERT_EQ(ins.rows.size(), 4u);
  EXPECT_TRUE(HasProblem(ins.problems, file.string(), 4, "re-projected"))
      << DumpProblems(ins.problems);
  EXPECT_EQ(ins.problems.size(), 1u) << DumpProblems(ins.problems);
  // Positions stay continuous: each step is the true ground distance.
  const LocalFrame frame(51.5, longitudes[0], 50);
  for (size_t i = 1; i < 4; ++i) {
    const double step =
        (ins.trajectory.poses()[i].translation() - ins.trajectory.poses()[i - 1].translation())
            .norm();
    const double truth =
        (frame.Enu(51.5, longitudes[i], 50) - frame.Enu(51.5, longitudes[i - 1], 50)).norm();
    EXPECT_NEAR(step, truth, 0.05 * truth) << i;
  }
}

TEST(Ins, StructuralFaultsThrow) {
  testing::TempDir dir;
  const fs::path missing = dir.path() / "ins.csv";
  EXPECT_TRUE(
      ThrowsInputError([&] { ReadIns(missing, Pose::Identity()); }, {missing.string(), "missing"}));
  const fs::path no_zone = dir.path() / "no_zone.csv";
  WriteText(no_zone, "timestamp,ins_status,latitude,longitude,altitude,northing,easting,down\n");
  EXPECT_TRUE(ThrowsInputError([&] { ReadIns(no_zone, Pose::Identity()); },
                               {no_zone.string() + ":1:", "utm_zone"}));
  const fs::path only_header = dir.path() / "only_header.csv";
  WriteText(only_header, testing::kInsHeader);
  EXPECT_TRUE(ThrowsInputError([&] { ReadIns(only_header, Pose::Identity()); },
                               {only_header.string(), "no valid INS rows"}));
}

// ---------------------------------------------------------------- GPS

TEST(Gps, ReadsFixesIntoALocalFrame) {
  testing::TempDir dir;
  const fs::path file = dir.path() / "gps.csv";
  std::string text = testing::kGpsHeader;
  text += testing::GpsRowText(1000, 51.76, -1.26, 100);
  text += testing::GpsRowText(2000, 51.76 + 1.0 / 3600, -1.26, 100);
  text += testing::GpsRowText(3000, 51.76 + 1.0 / 3600, -1.26 + 1.0 / 3600, 105);
  text += "4000,9,51.76,-1.26,100,-0.5,0.5,1.0,5735000,620000,-100,30U\n";   // 5 negative sigma
  text += "5000,9.5,51.76,-1.26,100,0.5,0.5,1.0,5735000,620000,-100,30U\n";  // 6 fractional count
  text += "6000,9,51.76,-1.26,100,0.5,0.5,1.0,5735000,620000,-100\n";        // 7 short
  text += "6000,9,51.76,-1.26,inf,0.5,0.5,1.0,5735000,620000,-100,30U\n";    // 8 inf
  text += testing::GpsRowText(2500, 51.76, -1.26, 100);                      // 9 backwards
  WriteText(file, text);
  const GpsData gps = ReadGps(file);
  ASSERT_EQ(gps.rows.size(), 3u);
  ASSERT_EQ(gps.ned.size(), 3u);
  EXPECT_EQ(gps.rows[1].num_satellites, 9);
  EXPECT_NEAR(gps.ned[0].norm(), 0.0, 1e-9);
  EXPECT_NEAR(gps.ned[1].x(), 30.92, 0.05);
  EXPECT_NEAR(gps.ned[2].y(), 19.18, 0.05);
  EXPECT_NEAR(gps.ned[2].z(), -5.0, 1e-3);
  const std::string f = file.string();
  EXPECT_TRUE(HasProblem(gps.problems, f, 5, "negative sigma")) << DumpProblems(gps.problems);
  EXPECT_TRUE(HasProblem(gps.problems, f, 6, "num_satellites")) << DumpProblems(gps.problems);
  EXPECT_TRUE(HasProblem(gps.problems, f, 7, "expected 12")) << DumpProblems(gps.problems);
  EXPECT_TRUE(HasProblem(gps.problems, f, 8, "'altitude'")) << DumpProblems(gps.problems);
  EXPECT_TRUE(HasProblem(gps.problems, f, 9, "not monotonic")) << DumpProblems(gps.problems);
  EXPECT_EQ(gps.problems.size(), 5u) << DumpProblems(gps.problems);
}

TEST(Gps, StructuralFaultsThrow) {
  testing::TempDir dir;
  const fs::path missing = dir.path() / "gps.csv";
  EXPECT_TRUE(ThrowsInputError([&] { ReadGps(missing); }, {missing.string(), "missing"}));
  const fs::path empty = dir.path() / "empty.csv";
  WriteText(empty, "");
  EXPECT_TRUE(ThrowsInputError([&] { ReadGps(empty); }, {empty.string(), "empty"}));
}

}  // namespace
}  // namespace bipm
