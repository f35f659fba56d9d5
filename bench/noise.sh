#!/usr/bin/env bash
# The noise benchmark (bench/noise.py): servopath with default settings against an
# OpenCV pipeline on the same seeded noisy scenes. Installs opencv-python-headless,
# numpy and scipy from PyPI when missing, builds and starts a release server, stops it at the end.
#
#   bench/noise.sh                 # 100 scenes per row
#   SCENES=20 bench/noise.sh
#   bench/noise.sh --few-seeds 2001,7,8   # the few-point rows pooled over seeds
set -euo pipefail
cd "$(dirname "$0")/.."
. bench/lib.sh
PORT=${PORT:-18183}
python3 -c 'import cv2, numpy, scipy' 2>/dev/null || pip install -q opencv-python-headless numpy scipy
cargo build --release --quiet --bin servopath
./target/release/servopath --bind "127.0.0.1:$PORT" > /dev/null 2>&1 &
SERVO=$!
trap 'kill $SERVO 2>/dev/null || true' EXIT
wait_up "$PORT"
still_running $SERVO
python3 bench/noise.py --url "http://127.0.0.1:$PORT" --scenes "${SCENES:-100}" "$@"
