#!/usr/bin/env bash
# The real-matches benchmark (bench/sift.py): photographs rendered as textured planes,
# SIFT matches sent as they come, servopath against OpenCV on the same matches. Installs
# opencv-python-headless, numpy, scikit-image (its bundled photographs) and cbor2 when missing,
# builds a release server pinned to core 0, runs the client on core 1, stops the server.
#
#   bench/sift.sh                  # 40 scenes per row
#   SCENES=20 bench/sift.sh
set -euo pipefail
cd "$(dirname "$0")/.."
. bench/lib.sh
PORT=${PORT:-18184}
python3 -c 'import cv2, numpy, skimage, cbor2' 2>/dev/null || pip install -q opencv-python-headless numpy scikit-image cbor2
cargo build --release --quiet --bin servopath
taskset -c 0 ./target/release/servopath --bind "127.0.0.1:$PORT" > /dev/null 2>&1 &
SERVO=$!
trap 'kill $SERVO 2>/dev/null || true' EXIT
wait_up "$PORT"
still_running $SERVO
taskset -c 1 python3 bench/sift.py --url "http://127.0.0.1:$PORT" --scenes "${SCENES:-40}" 2> >(grep -v libpng >&2)
