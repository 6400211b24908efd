// gcopter_measure.cpp -- timing driver for GCOPTER's ROS-free core (ZJU FAST Lab, MIT licence).
//
// Reads a point cloud (.npy, N x 3 float64 or float32, metres, world z-up) and runs the pipeline
// of upstream's global_planning node on it, its ROS parts replaced by the command line:
//   voxel map (VoxelMap::setOccupied per point) -> dilation (VoxelMap::dilate, ceil(r / voxel)
//   cells) -> route (sfc_gen::planPath: OMPL Informed RRT*, until its time-out) -> corridor
//   (VoxelMap::getSurf, sfc_gen::convexCover (FIRI), sfc_gen::shortCut) -> optimisation
//   (GCOPTER_PolytopeSFC::setup / optimize: MINCO + L-BFGS, weighted time).
// Every run rebuilds the whole pipeline from the points (the map is not reused between runs) and
// prints one JSON line on stdout: the wall time of each stage (std::chrono::steady_clock), success
// and the stage that failed, the lap, GCOPTER's own sampled limits and the trajectory sampled every
// --dt seconds (position, velocity, attitude quaternion w x y z with yaw 0, total thrust, body
// rate; from GCOPTER's flatness map).  Everything the headers print (FIRI and L-BFGS warnings)
// goes to stderr, so stdout carries only the JSON lines.
//
// Usage (all lengths in metres, angles in radians, SI units):
//   gcopter_measure --map FILE.npy --start X,Y,Z --goal X,Y,Z --bounds XL,XH,YL,YH,ZL,ZH
//                   [--voxel 0.25] [--dilate 0.5] [--rrt-timeout 0.01] [--vmax 4] [--omgmax 2.1]
//                   [--tilt 1.05] [--thrust-min 2] [--thrust-max 12] [--mass 0.61] [--grav 9.8]
//                   [--drag H,V,P] [--speed-eps 1e-4] [--weight-t 20] [--chi P,V,W,T,F]
//                   [--smoothing 1e-2] [--intervals 16] [--rel-tol 1e-5] [--progress 7]
//                   [--range 3] [--piece-length inf] [--dt 0.01] [--ds 0] [--seed S] [--rrt-retries 0]
//                   [--repeat N] [--warmup K] [--step] [--tag NAME] [--no-samples] [--corridor]
// Defaults are upstream's (global_planning.yaml and the node's literals: RRT time-out 0.01 s,
// convexCover progress 7 m and range 3 m, lengthPerPiece inf), except drag (0,0,0 here; pass
// --drag 0.7,0.8,0.01 for upstream's).
// --rrt-retries N: when Informed RRT* finds no route to the goal within its time-out, try again
// with 4x the time-out, up to N more times (upstream tries once); the route stage's time counts
// every attempt and the JSON line says how many there were and the last time-out.
// --ds D > 0: the sample step is shortened below --dt so that samples lie at most about D metres
// apart at the trajectory's top speed (found on a 1 ms grid).
// --step waits for one line on stdin before each run (EOF stops early), so that a caller can keep
// this process alive and interleave its runs with another planner's (A B A B timing).
// Exit status: 0 all runs succeeded, 1 some run failed, 2 bad input.
#include <chrono>
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <iostream>
#include <limits>
#include <sstream>
#include <string>
#include <unistd.h>
#include <vector>

#include <Eigen/Eigen>
#include <ompl/util/RandomNumbers.h>

#include "gcopter/geo_utils.hpp"  // gcopter.hpp uses it without including it
#include "gcopter/firi.hpp"
#include "gcopter/flatness.hpp"
#include "gcopter/gcopter.hpp"
#include "gcopter/sfc_gen.hpp"
#include "gcopter/trajectory.hpp"
#include "gcopter/voxel_map.hpp"

namespace {

using Clock = std::chrono::steady_clock;

[[noreturn]] void fail(const std::string &msg) {
  std::fprintf(stderr, "gcopter_measure: %s\n", msg.c_str());
  std::exit(2);
}

double ms_since(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

std::vector<double> parse_list(const std::string &flag, const std::string &text, size_t n) {
  std::vector<double> out;
  std::stringstream ss(text);
  std::string item;
  while (std::getline(ss, item, ',')) {
    char *end = nullptr;
    const double v = std::strtod(item.c_str(), &end);
    if (item.empty() || *end != '\0' || !std::isfinite(v)) fail(flag + ": not a number: '" + item + "'");
    out.push_back(v);
  }
  if (out.size() != n) fail(flag + " needs " + std::to_string(n) + " comma-separated numbers");
  return out;
}

double parse_number(const std::string &flag, const std::string &text) {
  char *end = nullptr;
  const double v = std::strtod(text.c_str(), &end);
  if (text.empty() || *end != '\0' || std::isnan(v)) fail(flag + ": not a number: '" + text + "'");
  return v;
}

// A .npy file holding an N x 3 array of little-endian float64 or float32 in C order.
std::vector<Eigen::Vector3d> read_npy(const std::string &path) {
  std::ifstream f(path, std::ios::binary);
  if (!f) fail("cannot open map file " + path);
  char magic[8];
  f.read(magic, 8);
  if (!f || std::memcmp(magic, "\x93NUMPY", 6) != 0) fail(path + ": not a .npy file");
  uint32_t hlen = 0;
  if (magic[6] == 1) {
    unsigned char b[2];
    f.read(reinterpret_cast<char *>(b), 2);
    hlen = b[0] | (b[1] << 8);
  } else {
    unsigned char b[4];
    f.read(reinterpret_cast<char *>(b), 4);
    hlen = b[0] | (b[1] << 8) | (b[2] << 16) | (uint32_t(b[3]) << 24);
  }
  std::string header(hlen, ' ');
  f.read(&header[0], hlen);
  if (!f) fail(path + ": truncated .npy header");
  size_t item = 0;
  if (header.find("'<f8'") != std::string::npos) item = 8;
  else if (header.find("'<f4'") != std::string::npos) item = 4;
  else fail(path + ": the array must be little-endian float64 or float32");
  if (header.find("'fortran_order': False") == std::string::npos) fail(path + ": the array must be in C order");
  const size_t s = header.find("'shape': (");
  if (s == std::string::npos) fail(path + ": no shape in the .npy header");
  long rows = -1, cols = -1;
  if (std::sscanf(header.c_str() + s + 10, "%ld, %ld)", &rows, &cols) != 2 || cols != 3 || rows < 1)
    fail(path + ": the array must be N x 3 with N >= 1");
  std::vector<char> raw(size_t(rows) * 3 * item);
  f.read(raw.data(), std::streamsize(raw.size()));
  if (!f) fail(path + ": fewer values than its shape says");
  std::vector<Eigen::Vector3d> pts;
  pts.reserve(size_t(rows));
  for (long i = 0; i < rows; ++i) {
    double v[3];
    for (int k = 0; k < 3; ++k) {
      const char *p = raw.data() + (size_t(i) * 3 + k) * item;
      if (item == 8) std::memcpy(&v[k], p, 8);
      else { float x; std::memcpy(&x, p, 4); v[k] = x; }
    }
    pts.emplace_back(v[0], v[1], v[2]);
  }
  return pts;
}

struct Config {
  std::string map, tag;
  Eigen::Vector3d start = Eigen::Vector3d::Constant(NAN), goal = Eigen::Vector3d::Constant(NAN);
  std::vector<double> bounds;
  double voxel = 0.25, dilate = 0.5, rrt_timeout = 0.01;
  double vmax = 4.0, omgmax = 2.1, tilt = 1.05, thrust_min = 2.0, thrust_max = 12.0;
  double mass = 0.61, grav = 9.8, speed_eps = 1e-4, weight_t = 20.0, smoothing = 1e-2;
  std::vector<double> drag = {0.0, 0.0, 0.0};
  std::vector<double> chi = {1e4, 1e4, 1e4, 1e4, 1e5};
  int intervals = 16;
  double rel_tol = 1e-5, progress = 7.0, range = 3.0, piece_length = INFINITY, dt = 0.01, ds = 0.0;
  long seed = -1;
  int rrt_retries = 0;
  int repeat = 1, warmup = 0;
  bool step = false, samples = true, corridor = false;
};

Config parse_args(int argc, char **argv) {
  Config c;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--step") { c.step = true; continue; }
    if (a == "--no-samples") { c.samples = false; continue; }
    if (a == "--corridor") { c.corridor = true; continue; }
    if (i + 1 >= argc) fail("unknown option or missing value: " + a);
    const std::string v = argv[++i];
    if (a == "--map") c.map = v;
    else if (a == "--tag") c.tag = v;
    else if (a == "--start") { auto x = parse_list(a, v, 3); c.start = {x[0], x[1], x[2]}; }
    else if (a == "--goal") { auto x = parse_list(a, v, 3); c.goal = {x[0], x[1], x[2]}; }
    else if (a == "--bounds") c.bounds = parse_list(a, v, 6);
    else if (a == "--drag") c.drag = parse_list(a, v, 3);
    else if (a == "--chi") c.chi = parse_list(a, v, 5);
    else if (a == "--voxel") c.voxel = parse_number(a, v);
    else if (a == "--dilate") c.dilate = parse_number(a, v);
    else if (a == "--rrt-timeout") c.rrt_timeout = parse_number(a, v);
    else if (a == "--vmax") c.vmax = parse_number(a, v);
    else if (a == "--omgmax") c.omgmax = parse_number(a, v);
    else if (a == "--tilt") c.tilt = parse_number(a, v);
    else if (a == "--thrust-min") c.thrust_min = parse_number(a, v);
    else if (a == "--thrust-max") c.thrust_max = parse_number(a, v);
    else if (a == "--mass") c.mass = parse_number(a, v);
    else if (a == "--grav") c.grav = parse_number(a, v);
    else if (a == "--speed-eps") c.speed_eps = parse_number(a, v);
    else if (a == "--weight-t") c.weight_t = parse_number(a, v);
    else if (a == "--smoothing") c.smoothing = parse_number(a, v);
    else if (a == "--intervals") c.intervals = int(parse_number(a, v));
    else if (a == "--rel-tol") c.rel_tol = parse_number(a, v);
    else if (a == "--progress") c.progress = parse_number(a, v);
    else if (a == "--range") c.range = parse_number(a, v);
    else if (a == "--piece-length") c.piece_length = parse_number(a, v);
    else if (a == "--dt") c.dt = parse_number(a, v);
    else if (a == "--ds") c.ds = parse_number(a, v);
    else if (a == "--seed") c.seed = long(parse_number(a, v));
    else if (a == "--rrt-retries") c.rrt_retries = int(parse_number(a, v));
    else if (a == "--repeat") c.repeat = int(parse_number(a, v));
    else if (a == "--warmup") c.warmup = int(parse_number(a, v));
    else fail("unknown option " + a);
  }
  if (c.map.empty()) fail("--map is required");
  if (!c.start.allFinite() || !c.goal.allFinite()) fail("--start and --goal are required");
  if (c.bounds.size() != 6) fail("--bounds is required");
  for (int k = 0; k < 3; ++k)
    if (!(c.bounds[2 * k + 1] > c.bounds[2 * k])) fail("--bounds: each high must exceed its low");
  if (!(c.voxel > 0) || !(c.dilate >= 0) || !(c.rrt_timeout > 0) || !(c.dt > 0) || !(c.ds >= 0) || c.intervals < 1 ||
      c.repeat < 1 || c.warmup < 0 || c.rrt_retries < 0 || !(c.mass > 0) || !(c.thrust_max > c.thrust_min))
    fail("a value is out of range (voxel, dt, rrt-timeout, mass > 0; dilate >= 0; thrust-max > thrust-min; "
         "intervals, repeat >= 1)");
  const double cells = (c.bounds[1] - c.bounds[0]) / c.voxel * (c.bounds[3] - c.bounds[2]) / c.voxel *
                       (c.bounds[5] - c.bounds[4]) / c.voxel;
  if (cells > 2.0e9) fail("the voxel grid would have " + std::to_string(cells) + " cells (cap 2e9)");
  return c;
}

struct Run {
  bool ok = false;
  std::string failed;  // the stage that failed ("" on success)
  double voxel_ms = 0, dilate_ms = 0, route_ms = 0, corridor_ms = 0, optimise_ms = 0, total_ms = 0;
  double cost = NAN, route_length = NAN, rrt_timeout = NAN;
  int route_attempts = 0;
  size_t route_points = 0, surface_points = 0, polytopes = 0;
  std::vector<Eigen::MatrixX4d> hpolys;
  Trajectory<5> traj;
};

// One whole pipeline, upstream's calls in upstream's order.
Run plan_once(const Config &c, const std::vector<Eigen::Vector3d> &points) {
  Run r;
  const auto t_all = Clock::now();
  auto t0 = Clock::now();
  const Eigen::Vector3i size(int((c.bounds[1] - c.bounds[0]) / c.voxel), int((c.bounds[3] - c.bounds[2]) / c.voxel),
                             int((c.bounds[5] - c.bounds[4]) / c.voxel));
  voxel_map::VoxelMap vmap(size, Eigen::Vector3d(c.bounds[0], c.bounds[2], c.bounds[4]), c.voxel);
  for (const auto &p : points)
    if (p.allFinite()) vmap.setOccupied(p);
  r.voxel_ms = ms_since(t0);

  t0 = Clock::now();
  vmap.dilate(int(std::ceil(c.dilate / vmap.getScale())));
  r.dilate_ms = ms_since(t0);
  auto finish = [&](const char *stage) {
    r.failed = stage;
    r.total_ms = ms_since(t_all);
    return r;
  };
  if (vmap.query(c.start) != 0) return finish("start_blocked");
  if (vmap.query(c.goal) != 0) return finish("goal_blocked");

  t0 = Clock::now();
  std::vector<Eigen::Vector3d> route;
  // planPath also returns OMPL's approximate solutions (a path that stops short of the goal).
  auto reached = [&]() { return route.size() >= 2 && (route.back() - c.goal).norm() <= 1e-6; };
  r.rrt_timeout = c.rrt_timeout;
  for (r.route_attempts = 1;; ++r.route_attempts, r.rrt_timeout *= 4.0) {
    route.clear();
    sfc_gen::planPath<voxel_map::VoxelMap>(c.start, c.goal, vmap.getOrigin(), vmap.getCorner(), &vmap,
                                           r.rrt_timeout, route);
    if (reached() || r.route_attempts > c.rrt_retries) break;
  }
  r.route_ms = ms_since(t0);
  r.route_points = route.size();
  if (!reached()) return finish("route");
  r.route_length = 0;
  for (size_t i = 1; i < route.size(); ++i) r.route_length += (route[i] - route[i - 1]).norm();

  t0 = Clock::now();
  std::vector<Eigen::Vector3d> surf;
  vmap.getSurf(surf);
  sfc_gen::convexCover(route, surf, vmap.getOrigin(), vmap.getCorner(), c.progress, c.range, r.hpolys);
  sfc_gen::shortCut(r.hpolys);
  r.corridor_ms = ms_since(t0);
  r.surface_points = surf.size();
  r.polytopes = r.hpolys.size();

  t0 = Clock::now();
  Eigen::Matrix3d ini, fin;
  ini << route.front(), Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero();
  fin << route.back(), Eigen::Vector3d::Zero(), Eigen::Vector3d::Zero();
  Eigen::VectorXd bounds(5), weights(5), physical(6);
  bounds << c.vmax, c.omgmax, c.tilt, c.thrust_min, c.thrust_max;
  weights << c.chi[0], c.chi[1], c.chi[2], c.chi[3], c.chi[4];
  physical << c.mass, c.grav, c.drag[0], c.drag[1], c.drag[2], c.speed_eps;
  gcopter::GCOPTER_PolytopeSFC opt;
  bool ok = opt.setup(c.weight_t, ini, fin, r.hpolys, c.piece_length, c.smoothing, c.intervals, bounds, weights,
                      physical);
  if (ok) r.cost = opt.optimize(r.traj, c.rel_tol);
  r.optimise_ms = ms_since(t0);
  if (!ok) return finish("optimise_setup");
  if (!std::isfinite(r.cost) || r.traj.getPieceNum() < 1) return finish("optimise");
  r.ok = true;
  r.total_ms = ms_since(t_all);
  return r;
}

void put_vec(std::string &s, const Eigen::VectorXd &v) {
  char buf[32];
  s += '[';
  for (int k = 0; k < v.size(); ++k) {
    std::snprintf(buf, sizeof buf, k ? ",%.9g" : "%.9g", v(k));
    s += buf;
  }
  s += ']';
}

// The JSON line of one run (samples and limits from GCOPTER's own flatness map, yaw 0).
std::string to_json(const Config &c, const Run &r, int run, bool warm) {
  char buf[1024];
  std::snprintf(buf, sizeof buf,
                "{\"tool\":\"gcopter\",\"tag\":\"%s\",\"run\":%d,\"warmup\":%s,\"ok\":%s,\"failed\":\"%s\","
                "\"stages_ms\":{\"voxel\":%.4f,\"dilate\":%.4f,\"route\":%.4f,\"corridor\":%.4f,"
                "\"optimise\":%.4f},\"total_ms\":%.4f,\"route_attempts\":%d,\"rrt_timeout_s\":%.6g,\"route_points\":%zu,\"route_length_m\":%.6g,"
                "\"surface_points\":%zu,\"polytopes\":%zu,\"cost\":%.9g",
                c.tag.c_str(), run, warm ? "true" : "false", r.ok ? "true" : "false", r.failed.c_str(), r.voxel_ms,
                r.dilate_ms, r.route_ms, r.corridor_ms, r.optimise_ms, r.total_ms, r.route_attempts,
                std::isfinite(r.rrt_timeout) ? r.rrt_timeout : -1.0, r.route_points,
                std::isfinite(r.route_length) ? r.route_length : -1.0, r.surface_points, r.polytopes,
                std::isfinite(r.cost) ? r.cost : -1.0);
  std::string s = buf;
  if (r.ok) {
    flatness::FlatnessMap fm;
    fm.reset(c.mass, c.grav, c.drag[0], c.drag[1], c.drag[2], c.speed_eps);
    const double lap = r.traj.getTotalDuration();
    double dt = c.dt;
    if (c.ds > 0) {  // a finer step where the trajectory is fast: samples at most about ds apart
      double top = 0;
      for (double t = 0; t < lap; t += 1e-3) top = std::max(top, r.traj.getVel(t).norm());
      top = std::max(top, r.traj.getVel(lap).norm());
      if (top * dt > c.ds) dt = c.ds / (1.02 * top);
    }
    const int n = int(std::floor(lap / dt + 1e-9)) + 1;
    std::string ts, ps, vs, qs, fs, ws;
    double vmax = 0, tilt = 0, fmin = INFINITY, fmax = -INFINITY, wmax = 0;
    for (int i = 0; i <= n; ++i) {
      const double t = i < n ? i * dt : lap;  // the last sample at the lap time
      if (i == n && lap - (n - 1) * dt < 1e-9) break;
      const Eigen::Vector3d p = r.traj.getPos(t), v = r.traj.getVel(t);
      double thr;
      Eigen::Vector4d q;
      Eigen::Vector3d w;
      fm.forward(v, r.traj.getAcc(t), r.traj.getJer(t), 0.0, 0.0, thr, q, w);
      vmax = std::max(vmax, v.norm());
      tilt = std::max(tilt, std::acos(std::min(1.0, 1.0 - 2.0 * (q(1) * q(1) + q(2) * q(2)))));
      fmin = std::min(fmin, thr), fmax = std::max(fmax, thr), wmax = std::max(wmax, w.norm());
      if (!c.samples) continue;
      const char *sep = ts.empty() ? "" : ",";
      std::snprintf(buf, sizeof buf, "%s%.6f", sep, t);
      ts += buf;
      ps += sep, vs += sep, qs += sep, ws += sep;
      put_vec(ps, p), put_vec(vs, v), put_vec(qs, q), put_vec(ws, w);
      std::snprintf(buf, sizeof buf, "%s%.9g", sep, thr);
      fs += buf;
    }
    std::snprintf(buf, sizeof buf,
                  ",\"lap_s\":%.9g,\"pieces\":%d,\"max_speed_mps\":%.6g,\"max_tilt_rad\":%.6g,"
                  "\"min_thrust_n\":%.6g,\"max_thrust_n\":%.6g,\"max_body_rate_radps\":%.6g",
                  lap, r.traj.getPieceNum(), vmax, tilt, fmin, fmax, wmax);
    s += buf;
    if (c.samples) {
      std::snprintf(buf, sizeof buf, ",\"dt_s\":%.9g", dt);
      s += buf;
      s += ",\"t_s\":[" + ts + "],\"pos_m\":[" + ps + "],\"vel_mps\":[" + vs + "],\"quat_wxyz\":[" + qs +
           "],\"thrust_n\":[" + fs + "],\"body_rate_radps\":[" + ws + "]";
    }
  }
  if (c.corridor) {  // H-form rows [a_x, a_y, a_z, b]: a . x + b <= 0 inside
    s += ",\"corridor\":[";
    for (size_t i = 0; i < r.hpolys.size(); ++i) {
      s += i ? ",[" : "[";
      for (int k = 0; k < r.hpolys[i].rows(); ++k) {
        if (k) s += ',';
        put_vec(s, r.hpolys[i].row(k).transpose());
      }
      s += ']';
    }
    s += ']';
  }
  s += "}\n";
  return s;
}

}  // namespace

int main(int argc, char **argv) {
  const Config c = parse_args(argc, argv);
  // The JSON goes to the original stdout; whatever the headers print goes to stderr.
  const int json_fd = dup(1);
  if (json_fd < 0 || dup2(2, 1) < 0) fail("cannot redirect stdout");
  FILE *out = fdopen(json_fd, "w");
  if (!out) fail("cannot open the JSON stream");
  if (c.seed >= 0) ompl::RNG::setSeed(std::uint_fast32_t(c.seed));
  const std::vector<Eigen::Vector3d> points = read_npy(c.map);

  int failures = 0;
  const int total = c.warmup + c.repeat;
  for (int i = 0; i < total; ++i) {
    if (c.step) {
      std::string line;
      if (!std::getline(std::cin, line)) break;
    }
    const Run r = plan_once(c, points);
    const bool warm = i < c.warmup;
    if (!r.ok && !warm) ++failures;
    const std::string line = to_json(c, r, warm ? i : i - c.warmup, warm);
    std::fputs(line.c_str(), out);
    std::fflush(out);
  }
  return failures ? 1 : 0;
}
