#!/usr/bin/env bash
# `make demo`: the simulated thesis campaign, end to end (expects scripts/env.sh to be sourced).
# `make demo` sets up and builds the workspace first, so every executable exists here; the
# stages are in scripts/demo_campaign.sh.
set -euo pipefail
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$ROOT"
exec bash scripts/demo_campaign.sh
