#!/usr/bin/env bash
# A simulated run through Velodyne packets and back (docs/dataset-format.md,
# "Velodyne packet captures"): sim -> localize, and sim -> export-pcap ->
# import-pcap (the original's IMU, GNSS, wheel, truth, map and extrinsics)
# -> localize; eval compares both against the ground truth.
#   tools/velodyne_roundtrip.sh [WORK_DIR, default build/velodyne_roundtrip] [SECONDS, default 20]
set -euo pipefail
cd "$(dirname "$0")/.."
fm="$PWD/build/tools/fleetmap"
work="${1:-build/velodyne_roundtrip}"
seconds="${2:-20}"
mkdir -p "$work" && cd "$work"
rm -rf run run_pcap run.pcap map.db run.csv run_pcap.csv report
"$fm" sim --out run --duration "$seconds" --no-truth-scene --quiet
"$fm" import --dataset run --db map.db --map city > /dev/null
"$fm" dataset export-pcap run --out run.pcap
meta() { python3 -c "import json; m = json.load(open('run/metadata.json')); print($1)"; }
# The simulator starts every sweep at azimuth 180 deg (tools/sim/lidar_model.hpp): cut there.
pose() { meta "','.join(repr(v) for v in m['extrinsics']['$1']['translation_m'] + m['extrinsics']['$1']['rotation_xyzw'])"; }
"$fm" dataset import-pcap run.pcap --out run_pcap --cut-azimuth 180 \
  --start-unix "$(meta "repr(m['start_unix_s'])")" \
  --origin "$(meta "'%r,%r,%r' % (m['origin']['lat_deg'], m['origin']['lon_deg'], m['origin']['alt_m'])")" \
  --imu run/imu.csv --gnss run/gnss.csv --wheel run/wheel.csv --ground-truth run/ground_truth.csv \
  --prior-map run/prior_map.pcd --lidar-to-base "$(pose lidar_to_base)" --imu-to-base "$(pose imu_to_base)"
for ds in run run_pcap; do
  "$fm" localize --dataset "$ds" --db map.db --map city --method ndt++ --out "$ds.csv" > /dev/null
done
"$fm" eval --dataset run run.csv run_pcap.csv --out report
