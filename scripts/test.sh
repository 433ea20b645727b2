#!/usr/bin/env bash
# The test command: builds everything (scripts/setup.sh), then runs the Rust and Python test suites.
# Real-data tests use ../shared/vividex-data (or $VIVIDEX_DATA) and are skipped without it.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
. .venv/bin/activate
cargo test --release -p vividex-core
python -m pytest -q tests "$@"
