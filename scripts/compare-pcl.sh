#!/usr/bin/env bash
# Side by side with PCL (issue 14, item 6): normals + principal curvatures at one radius on the same cloud, PCL's
# NormalEstimationOMP + PrincipalCurvaturesEstimation against `nozzle-grasp features`, in one run on this machine.
# Not part of CI (it installs libpcl-dev, several hundred MB).
#
#   scripts/compare-pcl.sh [CLOUD.ply] [RADIUS_M]
#
# Default cloud: a synthetic 848×480 STAR-24C frame in front of a lab wall (~400k points, written by `synth`);
# default radius 0.01 m. Prints both times (whole processes, reading included, best of 3 each), the ratio, and the
# machine's core count. Both sides use every core (PCL through OpenMP, ours through rayon).
set -euo pipefail
cd "$(dirname "$0")/.."
radius="${2:-0.01}"
work="$(mktemp -d)"
trap 'rm -rf "$work"' EXIT

if ! pkg-config --exists pcl_features 2>/dev/null; then
  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libpcl-dev pkg-config g++ >/dev/null
fi

cargo build --release --quiet
bin=target/release/nozzle-grasp
cloud="${1:-}"
if [[ -z "$cloud" ]]; then
  "$bin" synth --target star24c --background lab -o "$work/frame" -q
  cloud="$work/frame.ply"
fi

cat >"$work/pcl_features.cpp" <<'CPP'
// Normals and principal curvatures of a PLY with PCL (radius search, OpenMP normals), timed without the read.
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <pcl/features/normal_3d_omp.h>
#include <pcl/features/principal_curvatures.h>
#include <pcl/io/ply_io.h>
#include <pcl/search/kdtree.h>

int main(int argc, char **argv) {
  if (argc < 3) { std::fprintf(stderr, "usage: pcl_features CLOUD.ply RADIUS\n"); return 2; }
  pcl::PointCloud<pcl::PointXYZ>::Ptr cloud(new pcl::PointCloud<pcl::PointXYZ>);
  if (pcl::io::loadPLYFile(argv[1], *cloud) < 0) { std::fprintf(stderr, "cannot read %s\n", argv[1]); return 2; }
  const double r = std::atof(argv[2]);
  auto t0 = std::chrono::steady_clock::now();
  pcl::search::KdTree<pcl::PointXYZ>::Ptr tree(new pcl::search::KdTree<pcl::PointXYZ>);
  pcl::NormalEstimationOMP<pcl::PointXYZ, pcl::Normal> ne;
  ne.setInputCloud(cloud);
  ne.setSearchMethod(tree);
  ne.setRadiusSearch(r);
  ne.setViewPoint(0, 0, 0);
  pcl::PointCloud<pcl::Normal>::Ptr normals(new pcl::PointCloud<pcl::Normal>);
  ne.compute(*normals);
  auto t1 = std::chrono::steady_clock::now();
  pcl::PrincipalCurvaturesEstimation<pcl::PointXYZ, pcl::Normal, pcl::PrincipalCurvatures> pc;
  pc.setInputCloud(cloud);
  pc.setInputNormals(normals);
  pc.setSearchMethod(tree);
  pc.setRadiusSearch(r);
  pcl::PointCloud<pcl::PrincipalCurvatures> curv;
  pc.compute(curv);
  auto t2 = std::chrono::steady_clock::now();
  auto ms = [](auto a, auto b) { return std::chrono::duration<double, std::milli>(b - a).count(); };
  std::printf("%zu points: normals %.0f ms, curvatures %.0f ms\n", cloud->size(), ms(t0, t1), ms(t1, t2));
  return 0;
}
CPP
# shellcheck disable=SC2046
g++ -O2 -fopenmp -std=c++17 "$work/pcl_features.cpp" -o "$work/pcl_features" \
  $(pkg-config --cflags --libs pcl_features pcl_io pcl_search pcl_kdtree pcl_common)

best() { # best wall time (s) of 3 runs of a command
  local b=1e9
  for _ in 1 2 3; do
    local s e
    s=$(date +%s.%N)
    "$@" >/dev/null
    e=$(date +%s.%N)
    b=$(echo "$b $s $e" | awk '{t = $3 - $2; print (t < $1 ? t : $1)}')
  done
  echo "$b"
}
"$work/pcl_features" "$cloud" "$radius"
pcl_s=$(best "$work/pcl_features" "$cloud" "$radius")
ours_s=$(best "$bin" features "$cloud" --radius "$radius" -o "$work/ours.ply" -q)
echo "cloud $cloud, radius $radius m, $(nproc) cores"
echo "PCL 1.13 (read + NormalEstimationOMP + PrincipalCurvaturesEstimation): $(printf '%.3f' "$pcl_s") s"
echo "nozzle-grasp features (read + normals + curvatures + PLY write):       $(printf '%.3f' "$ours_s") s"
echo "ratio PCL / ours: $(echo "$pcl_s $ours_s" | awk '{printf "%.1f", $1 / $2}')x"
